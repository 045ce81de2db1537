//! The shipped systemd unit, udev rule and example configuration agree with each other and
//! with the daemon, and `systemd-analyze verify` finds nothing to say about the unit (CI
//! installs systemd and sets ENDOBRIDGE_REQUIRE_SYSTEMD=1, so there the check cannot be
//! skipped).

use std::path::Path;
use std::process::Command;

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
    let out = Command::new("systemd-analyze")
        .arg("verify")
        .arg(&path)
        .output()
        .unwrap();
    let said = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success(), "{said}");
    // verify exits 0 on unknown keys and bad values: any line about our unit is a finding
    let findings: Vec<&str> = said
        .lines()
        .filter(|l| l.contains("endobridge.service"))
        .collect();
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
    let out = Command::new("systemd-analyze")
        .arg("verify")
        .arg(&bad)
        .output()
        .unwrap();
    assert!(String::from_utf8_lossy(&out.stderr).contains("WatchdogSex"));
}
