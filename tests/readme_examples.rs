//! The README's examples of the daemon and of the rig simulator, run as a user pastes them
//! (issue 20): each `sh` block of those sections, line by line in bash, a line ending in `&`
//! or followed by a line marked `# in another shell` in the background, every command's exit
//! status checked. What is changed, and only that: `cargo run --release [-p endobridge-sim]
//! --` is the binary this test build made (a release build inside a test would take minutes),
//! `/tmp/rig` a path of the test's own, and the shipped configuration's scene is 20 000
//! triangles instead of 1M, its cache and recordings in the test's folder (a debug build bakes
//! the 1M phantom in minutes, not the release build's 18 s). The order is the README's: the
//! simulator starts first and waits for the daemon, which bakes before it opens the rig.

mod common;
use common::{number_after, number_before, sim_bin};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// A README line with the test build's binaries for `cargo run --release [-p endobridge-sim]
/// --` and the rig's link in `dir` for `/tmp/rig`.
fn as_built(line: &str, sim: &Path, dir: &Path) -> String {
    line.replace(
        "cargo run --release -p endobridge-sim --",
        &sim.display().to_string(),
    )
    .replace("cargo run --release --", env!("CARGO_BIN_EXE_endobridge"))
    .replace("/tmp/rig", &dir.join("rig").display().to_string())
}

/// The `sh` blocks of the README section titled `title`.
fn blocks(title: &str) -> Vec<Vec<String>> {
    let readme = std::fs::read_to_string(root().join("README.md")).unwrap();
    let start = readme
        .find(&format!("\n## {title}\n"))
        .unwrap_or_else(|| panic!("README has no section {title:?}"));
    let section = &readme[start + 1..];
    let section = &section[..section[3..].find("\n## ").map_or(section.len(), |i| i + 3)];
    let mut out = Vec::new();
    let mut it = section.split("```");
    it.next();
    while let (Some(code), _) = (it.next(), it.next()) {
        if let Some(body) = code.strip_prefix("sh\n") {
            out.push(body.lines().map(str::to_string).collect());
        }
    }
    assert!(!out.is_empty(), "no sh block under {title:?}");
    out
}

struct Run {
    line: String,
    child: Child,
    out: PathBuf,
}

/// Run a block's lines in `dir` as the README says, with `subst` applied to each; the
/// commands' outputs, in order, once all have ended (at most `limit`).
fn run_block(
    lines: &[String],
    subst: &dyn Fn(&str) -> String,
    dir: &Path,
    limit: Duration,
) -> Vec<(String, String)> {
    let mut bg: Vec<Run> = Vec::new();
    let mut done = Vec::new();
    let t = Instant::now();
    for (i, raw) in lines.iter().enumerate() {
        let code = raw.split(" #").next().unwrap_or("").trim();
        if code.is_empty() || code.starts_with('#') {
            continue;
        }
        let next_is_other_shell = lines
            .get(i + 1)
            .is_some_and(|l| l.contains("# in another shell"));
        let background = code.ends_with('&') || next_is_other_shell;
        let cmd = subst(code.trim_end_matches('&').trim());
        let out = dir.join(format!("out{i}.txt"));
        let child = Command::new("bash")
            .arg("-c")
            .arg(format!("{cmd} > {} 2>&1", out.display()))
            .current_dir(root())
            .env_remove("RUST_BACKTRACE")
            .env_remove("RUNTIME_DIRECTORY")
            .stdin(Stdio::null())
            .spawn()
            .unwrap();
        let r = Run {
            line: raw.clone(),
            child,
            out,
        };
        if background {
            bg.push(r);
        } else {
            done.push(finish(r, t, limit));
        }
    }
    for r in bg {
        done.push(finish(r, t, limit));
    }
    done
}

fn finish(mut r: Run, t: Instant, limit: Duration) -> (String, String) {
    let status = loop {
        if let Some(s) = r.child.try_wait().unwrap() {
            break s;
        }
        if t.elapsed() > limit {
            let _ = r.child.kill();
            panic!("`{}` still running after {limit:?}", r.line);
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    let out = std::fs::read_to_string(&r.out).unwrap_or_default();
    assert!(status.success(), "`{}` failed ({status}):\n{out}", r.line);
    (r.line, out)
}

fn output_of<'a>(outs: &'a [(String, String)], needle: &str) -> &'a str {
    &outs
        .iter()
        .find(|(l, _)| l.contains(needle))
        .unwrap_or_else(|| panic!("no command with {needle:?}"))
        .1
}

#[test]
fn the_daemon_example_plays_the_simulator_through_the_daemon_as_pasted() {
    let dir = tempfile::tempdir().unwrap();
    let sim = sim_bin();
    let shipped = std::fs::read_to_string(root().join("systemd/endobridge.toml")).unwrap();
    let d = dir.path().display().to_string();
    let cfg = shipped
        .replace("triangles = 1000000", "triangles = 20000")
        .replace(
            "/var/lib/endobridge/phantom.ebscene",
            &format!("{d}/phantom.ebscene"),
        )
        .replace("/var/lib/endobridge/sessions", &format!("{d}/sessions"));
    assert_ne!(
        cfg, shipped,
        "the shipped configuration changed: update this test"
    );
    let cfg_path = dir.path().join("endobridge.toml");
    std::fs::write(&cfg_path, cfg).unwrap();
    let subst = |l: &str| {
        as_built(l, &sim, dir.path())
            .replace("systemd/endobridge.toml", &cfg_path.display().to_string())
    };
    let block = &blocks("The daemon")[0];
    let outs = run_block(block, &subst, dir.path(), Duration::from_secs(300));
    let daemon = output_of(&outs, " run --config");
    let sim_out = output_of(&outs, "endobridge-sim -- play");
    println!("{sim_out}\n{daemon}");
    assert!(
        sim_out.contains("waiting for a host"),
        "the simulator started first:\n{sim_out}"
    );
    assert!(
        sim_out.contains("played wall-push (6001 samples"),
        "{sim_out}"
    );
    let samples = number_before(daemon, "samples (");
    assert!(
        samples >= 6000,
        "the daemon answered the scenario: {samples} samples\n{daemon}"
    );
    assert!(number_before(daemon, "events to") > 6000, "{daemon}");
}

#[test]
fn the_simulator_example_runs_against_the_rig_command_as_pasted() {
    let dir = tempfile::tempdir().unwrap();
    let sim = sim_bin();
    let subst = |l: &str| as_built(l, &sim, dir.path());
    let block = &blocks("The rig simulator")[0];
    let outs = run_block(block, &subst, dir.path(), Duration::from_secs(120));
    assert!(output_of(&outs, "-- list").contains("intubation"));
    let sim_out = output_of(&outs, "play intubation");
    let rig_out = output_of(&outs, "rig --serial");
    assert!(sim_out.contains("played intubation"), "{sim_out}");
    let samples = number_after(rig_out, "(samples");
    assert!(
        samples > 15_000,
        "the rig answered the scenario: {samples}\n{rig_out}"
    );
}
