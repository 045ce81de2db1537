//! The shipped systemd unit, udev rule and example configuration agree with each other and
//! with the daemon, `systemd-analyze verify` finds nothing to say about the unit, alone or
//! with the window drop-in, and `systemd-analyze security` rates its exposure at most 2.2
//! (CI installs systemd and sets ENDOBRIDGE_REQUIRE_SYSTEMD=1, so there the checks cannot be
//! skipped).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn shipped(name: &str) -> String {
    std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("systemd")
            .join(name),
    )
    .unwrap()
}

fn key(unit: &str, k: &str) -> Vec<String> {
    unit.lines()
        .filter_map(|l| l.strip_prefix(&format!("{k}=")))
        .map(str::to_string)
        .collect()
}

#[test]
fn the_unit_is_a_notify_service_with_a_watchdog_and_reaches_the_rig() {
    let u = shipped("endobridge.service");
    assert_eq!(key(&u, "Type"), ["notify"]);
    assert_eq!(key(&u, "Restart"), ["on-failure"]);
    assert!(!key(&u, "WatchdogSec").is_empty());
    let fams = key(&u, "RestrictAddressFamilies").join(" ");
    assert!(
        fams.contains("AF_CAN") && fams.contains("AF_UNIX"),
        "{fams}"
    );
    let dev = key(&u, "DeviceAllow").join(" ");
    assert!(
        dev.contains("ttyUSB") && dev.contains("ttyACM") && dev.contains("hidraw"),
        "{dev}"
    );
    // the handshake kept across a restart (SPEC.md §8.5) lives where a restart leaves it
    assert_eq!(key(&u, "RuntimeDirectory"), ["endobridge"]);
    assert_eq!(key(&u, "RuntimeDirectoryPreserve"), ["restart"]);
    let exec = key(&u, "ExecStart").join(" ");
    assert!(
        exec.contains("run --config /etc/endobridge/endobridge.toml"),
        "{exec}"
    );
    // the udev rule's stable name is the example configuration's device
    let rules = shipped("99-endobridge-rig.rules");
    assert!(rules.contains("SYMLINK+=\"endobridge-rig\""));
    let cfg = endobridge::service::config::DaemonConfig::parse(
        "endobridge.toml",
        &shipped("endobridge.toml"),
        Path::new("/etc/endobridge"),
    )
    .unwrap();
    assert_eq!(cfg.file.rig.device, "/dev/endobridge-rig");
    for line in rules
        .lines()
        .filter(|l| !l.trim().is_empty() && !l.starts_with('#'))
    {
        assert!(line.starts_with("SUBSYSTEM==\""), "{line}");
        assert_eq!(
            line.matches('"').count() % 2,
            0,
            "unbalanced quotes: {line}"
        );
    }
}

/// The lines of `systemd-analyze verify`'s output about our unit or its drop-ins: verify exits
/// 0 on unknown keys and bad values, so any such line is a finding.
fn findings_of(said: &str) -> Vec<&str> {
    said.lines()
        .filter(|l| l.contains("endobridge.service"))
        .collect()
}

#[test]
fn systemd_analyze_verify_finds_nothing() {
    let have = Command::new("systemd-analyze")
        .arg("--version")
        .output()
        .is_ok();
    if !have {
        assert!(
            std::env::var_os("ENDOBRIDGE_REQUIRE_SYSTEMD").is_none(),
            "systemd-analyze is required here but missing"
        );
        eprintln!("systemd-analyze is not installed: verify skipped");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let unit = shipped("endobridge.service")
        .replace("/usr/bin/endobridge", env!("CARGO_BIN_EXE_endobridge"));
    let path = dir.path().join("endobridge.service");
    std::fs::write(&path, unit).unwrap();
    let (out, said) = verify(&path);
    assert!(out.status.success(), "{said}");
    // verify exits 0 on unknown keys and bad values: any line about our unit is a finding
    let findings = findings_of(&said);
    assert!(findings.is_empty(), "{findings:#?}");

    // and the check can fail: a misspelt key is reported
    let bad = dir.path().join("bad.service");
    std::fs::write(
        &bad,
        shipped("endobridge.service")
            .replace("/usr/bin/endobridge", env!("CARGO_BIN_EXE_endobridge"))
            .replace("WatchdogSec", "WatchdogSex"),
    )
    .unwrap();
    let (out, said) = verify(&bad);
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("WatchdogSex"),
        "{said}"
    );
}

/// Whether `systemd-analyze` runs here. Where it does not, `what` is skipped, except where
/// ENDOBRIDGE_REQUIRE_SYSTEMD is set (CI), where that is a failure.
fn systemd_analyze_here(what: &str) -> bool {
    if Command::new("systemd-analyze")
        .arg("--version")
        .output()
        .is_ok()
    {
        return true;
    }
    assert!(
        std::env::var_os("ENDOBRIDGE_REQUIRE_SYSTEMD").is_none(),
        "systemd-analyze is required here but missing"
    );
    eprintln!("systemd-analyze is not installed: {what} skipped");
    false
}

/// The shipped unit with the daemon at the built binary's path (verify checks that the
/// binaries exist).
fn unit_here() -> String {
    shipped("endobridge.service").replace("/usr/bin/endobridge", env!("CARGO_BIN_EXE_endobridge"))
}

/// Writes `unit` as `dir`/endobridge.service and `window`, if any, as its drop-in
/// `dir`/endobridge.service.d/window.conf, where systemd-analyze looks for the drop-ins of
/// the unit file it is given. Returns the unit's path.
fn install(dir: &Path, unit: &str, window: Option<&str>) -> PathBuf {
    std::fs::create_dir_all(dir).unwrap();
    let path = dir.join("endobridge.service");
    std::fs::write(&path, unit).unwrap();
    if let Some(window) = window {
        let d = dir.join("endobridge.service.d");
        std::fs::create_dir_all(&d).unwrap();
        std::fs::write(d.join("window.conf"), window).unwrap();
    }
    path
}

/// `systemd-analyze verify` of the unit at `path`: its exit, and all it said.
fn verify(path: &Path) -> (Output, String) {
    let out = Command::new("systemd-analyze")
        .arg("verify")
        .arg(path)
        .output()
        .unwrap();
    let said = output_text(&out);
    (out, said)
}

fn output_text(out: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    )
}

/// The overall exposure (0 to 10, lower is better) that `systemd-analyze security` gives the
/// unit file at `path`, from its line "→ Overall exposure level for endobridge.service: 2.2
/// OK" ("->" outside UTF-8 locales).
fn exposure(path: &Path) -> f64 {
    let out = Command::new("systemd-analyze")
        .args(["security", "--offline=yes"])
        .arg(path)
        .output()
        .unwrap();
    let said = output_text(&out);
    assert!(out.status.success(), "{said}");
    said.lines()
        .find_map(|l| {
            let (_, rest) = l.split_once("Overall exposure level for ")?;
            let (_, level) = rest.split_once(": ")?;
            level.split_whitespace().next()?.parse::<f64>().ok()
        })
        .unwrap_or_else(|| panic!("no overall exposure level in:\n{said}"))
}

#[test]
fn the_unit_reaches_the_gpu() {
    let u = shipped("endobridge.service");
    assert_eq!(key(&u, "DevicePolicy"), ["closed"]);
    let dev = key(&u, "DeviceAllow");
    // the DRM nodes (/dev/dri/card*, renderD*) and the NVIDIA driver's, under both of its
    // drivers' names for major 195 in /proc/devices
    for want in [
        "char-drm rw",
        "char-nvidia-frontend rw",
        "char-nvidia rw",
        "char-nvidiactl rw",
        "char-nvidia-uvm rw",
    ] {
        assert!(dev.iter().any(|d| d == want), "{want} is not in {dev:#?}");
    }
    let groups: Vec<String> = key(&u, "SupplementaryGroups")
        .iter()
        .flat_map(|g| g.split_whitespace().map(str::to_string).collect::<Vec<_>>())
        .collect();
    for want in ["dialout", "plugdev", "render", "video"] {
        assert!(
            groups.iter().any(|g| g == want),
            "{want} is not in {groups:?}"
        );
    }
    // the user made at install time has those groups: the unit's install comment and the
    // README say so
    let useradd = format!("useradd --system --groups {} endobridge", groups.join(","));
    assert!(u.contains(&useradd), "the unit does not say `{useradd}`");
    let readme =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("README.md")).unwrap();
    assert!(
        readme.contains(&useradd),
        "the README does not say `{useradd}`"
    );
    // the NVIDIA driver reads /proc/driver/nvidia, which ProcSubset=pid would hide
    assert!(key(&u, "ProcSubset").is_empty());
    assert_eq!(key(&u, "PrivateTmp"), ["yes"]);
}

#[test]
fn the_window_drop_in_reaches_the_display_and_keeps_the_hardening() {
    let w = shipped("endobridge.service.d/window.conf");
    let env = key(&w, "Environment").join(" ");
    assert!(env.split_whitespace().any(|e| e == "DISPLAY=:0"), "{env}");
    // X11's socket directory, from the host's /tmp into the private one
    let binds = key(&w, "BindReadOnlyPaths");
    assert!(
        binds
            .iter()
            .any(|b| b.trim_start_matches('-') == "/tmp/.X11-unix"),
        "{binds:?}"
    );
    // it only adds: no hardening key of the unit is set (so undone) here
    for k in [
        "PrivateTmp",
        "ProtectSystem",
        "ProtectHome",
        "DevicePolicy",
        "DeviceAllow",
        "NoNewPrivileges",
        "CapabilityBoundingSet",
        "SystemCallFilter",
        "RestrictAddressFamilies",
    ] {
        assert!(key(&w, k).is_empty(), "window.conf sets {k}=");
    }
    // and the unit keeps its private /tmp
    assert_eq!(key(&shipped("endobridge.service"), "PrivateTmp"), ["yes"]);
}

#[test]
fn systemd_analyze_verify_finds_nothing_with_the_window_drop_in() {
    if !systemd_analyze_here("verify with the window drop-in") {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let window = shipped("endobridge.service.d/window.conf");
    let path = install(&dir.path().join("window"), &unit_here(), Some(&window));
    let (out, said) = verify(&path);
    assert!(out.status.success(), "{said}");
    // any line about the unit or its drop-in (endobridge.service.d/window.conf) is a finding
    let findings = findings_of(&said);
    assert!(findings.is_empty(), "{findings:#?}");

    // and verify reads the drop-in: a misspelt key in it is reported
    let bad = install(
        &dir.path().join("bad"),
        &unit_here(),
        Some(&window.replace("BindReadOnlyPaths", "BindReadOnlyPathz")),
    );
    let (_, said) = verify(&bad);
    assert!(
        said.contains("window.conf") && said.contains("BindReadOnlyPathz"),
        "{said}"
    );
}

#[test]
fn systemd_analyze_security_exposure_is_at_most_2_2() {
    if !systemd_analyze_here("security") {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let plain = exposure(&install(&dir.path().join("plain"), &unit_here(), None));
    assert!(
        plain <= 2.2,
        "the unit's exposure is {plain}, more than 2.2"
    );
    let window = shipped("endobridge.service.d/window.conf");
    let with_window = exposure(&install(
        &dir.path().join("window"),
        &unit_here(),
        Some(&window),
    ));
    assert!(
        with_window <= 2.2,
        "the unit's exposure with the window drop-in is {with_window}, more than 2.2"
    );

    // and the check can fail: the unit without its hardening scores far higher
    const HARDENING: [&str; 11] = [
        "NoNewPrivileges=",
        "Protect",
        "Private",
        "Restrict",
        "LockPersonality=",
        "SystemCall",
        "CapabilityBoundingSet=",
        "AmbientCapabilities=",
        "DevicePolicy=",
        "DeviceAllow=",
        "UMask=",
    ];
    let stripped: String = unit_here()
        .lines()
        .filter(|l| !HARDENING.iter().any(|k| l.starts_with(k)))
        .map(|l| format!("{l}\n"))
        .collect();
    assert!(!stripped.contains("ProtectSystem="));
    let bare = exposure(&install(&dir.path().join("stripped"), &stripped, None));
    assert!(
        bare > 2.2,
        "the unit without its hardening still scores {bare}"
    );
}

#[test]
fn the_report_template_unit_verifies_and_runs_one_report_per_instance() {
    let u = shipped("endobridge-report@.service");
    assert_eq!(key(&u, "Type"), ["oneshot"]);
    let exec = key(&u, "ExecStart");
    assert!(
        exec.len() == 1 && exec[0].contains(" report ") && exec[0].ends_with(" %f"),
        "{exec:?}"
    );
    if !systemd_analyze_here("verify of endobridge-report@.service") {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let unit = u.replace("/usr/bin/endobridge", env!("CARGO_BIN_EXE_endobridge"));
    let path = dir.path().join("endobridge-report@.service");
    std::fs::write(&path, unit).unwrap();
    // an instance for a recording's escaped path, as the unit's comment makes it
    let instance = dir
        .path()
        .join("endobridge-report@var-lib-endobridge-sessions-s\\x2d1.mcap.service");
    std::os::unix::fs::symlink(&path, &instance).unwrap();
    for p in [&path, &instance] {
        let (out, said) = verify(p);
        assert!(out.status.success(), "{said}");
        let findings: Vec<&str> = said
            .lines()
            .filter(|l| l.contains("endobridge-report"))
            .collect();
        assert!(findings.is_empty(), "{findings:#?}");
    }
    // no more exposed than the daemon's own unit
    let level = exposure(&path);
    assert!(level <= 2.2, "exposure {level}");
}
