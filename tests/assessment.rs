//! The assessment (issue 14) against sessions with known answers: a band of a tube seen, a
//! session that never retroflexes, one that reaches the pylorus at a known time, one in
//! red-out for a known time, the same session sampled at 20 and 60 views a second, and
//! damaged recordings. Each session is a simulator scenario written through the daemon's own
//! recorder (`session::write_rx`) and assessed as `endobridge report` assesses it.

use endobridge::assess::run::{Assessing, Options};
use endobridge::assess::{Assessment, Part};
use endobridge::config::{Effect, Scene};
use endobridge::scene::{self, BakedScene, Silent};
use endobridge::service::config::DaemonConfig;
use glam::DVec3;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

const TUBE_R: f64 = 10.0;
const TUBE_LEN: f64 = 300.0;

fn require_gpu() -> bool {
    std::env::var_os("ENDOBRIDGE_REQUIRE_GPU").is_some()
}

/// A straight open tube along +z, radius 10 mm, 300 mm long.
fn tube() -> &'static BakedScene {
    static T: OnceLock<BakedScene> = OnceLock::new();
    T.get_or_init(|| {
        // rings every millimetre, 64 corners each, wound so the normals face the axis
        let mesh = endobridge::scene::mesh::Mesh::straight_tube(TUBE_R, 300.0, 300, 64);
        let mut s = Scene::builtin();
        s.file.phantom = None;
        s.file.effects.enabled.retain(|e| *e != Effect::Zline);
        s.file.textures.size = 16;
        s.name = "tube".into();
        scene::bake_mesh(&s, mesh, scene::topology::Orientation::Keep, &Silent).expect("bakes")
    })
}

fn phantom() -> &'static BakedScene {
    static P: OnceLock<BakedScene> = OnceLock::new();
    P.get_or_init(|| {
        let s = Scene::parse(
            "p.toml",
            "seed = 2015\n[phantom]\ntriangles = 20000\n[textures]\nsize = 64\n",
            Path::new("."),
        )
        .unwrap();
        scene::bake(&s, &Silent).unwrap()
    })
}

fn cfg() -> DaemonConfig {
    DaemonConfig::parse(
        "d.toml",
        "[rig]\ntransport = \"serial\"\ndevice = \"/dev/null\"\n",
        Path::new("."),
    )
    .unwrap()
}

/// The assessment's options: `fps` ID-buffer views a second at `width`×`height`.
fn at(fps: f64, width: u32, height: u32) -> Options {
    Options { fps, width, height }
}

fn assessing(b: &BakedScene, o: Options) -> Option<Assessing> {
    let a = Assessing::with_scene(cfg(), b.clone(), "test".into(), o);
    if a.adapter().is_none() {
        assert!(!require_gpu(), "no GPU adapter: {:?}", a.no_coverage);
        eprintln!("skipped: no GPU adapter ({:?})", a.no_coverage);
        return None;
    }
    Some(a)
}

/// A scenario's stream recorded as the daemon records it, with the example calibration.
fn record(dir: &Path, name: &str, scenario: &str) -> PathBuf {
    let sc = endobridge_sim::Scenario::parse(name, scenario).expect("the scenario parses");
    let path = dir.join(format!("{name}.mcap"));
    let info = endobridge::session::SessionInfo {
        calibration_toml: toml::to_string(&endobridge::rig::calibration::Calibration::example())
            .unwrap(),
        scene_hash: String::new(),
    };
    let r = endobridge::session::write_rx(&path, &info, &sc.chunks(usize::MAX)).unwrap();
    assert!(!r.failed() && r.dropped == 0);
    path
}

/// Keyframes of insertion (mm) and knobs (up/down, left/right, degrees) at times (s),
/// linear between them: the example calibration's 100 counts a mm and 1 mrad a count.
fn scenario(keys: &[(f64, f64, f64, f64)]) -> String {
    let mut s = String::from("rate_hz = 1000\ninterpolation = \"linear\"\n");
    for (t, ins, ud, lr) in keys {
        s.push_str(&format!(
            "[[key]]\nt_s = {t}\ninsertion_counts = {}\nknob_ud_counts = {}\nknob_lr_counts = {}\n",
            (ins * 100.0).round() as i32,
            (ud.to_radians() * 1000.0).round() as i32,
            (lr.to_radians() * 1000.0).round() as i32
        ));
    }
    s
}

/// The tip's position for an insertion, knobs straight, as the daemon's scope model puts it.
fn tip_at(b: &BakedScene, insertion_mm: f64) -> DVec3 {
    let mut scope =
        endobridge::scope::Endoscope::new(cfg().file.scope, &b.meta.centerline, b.meta.junction_mm);
    scope
        .pose(&endobridge::rig::calibration::ScopeInput {
            insertion_mm,
            ..Default::default()
        })
        .tip_mm()
}

#[test]
fn a_session_down_a_tube_sees_the_band_the_geometry_says_within_two_percent() {
    let b = tube();
    let o = at(20.0, 320, 256);
    let Some(mut s) = assessing(b, o) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let (a_mm, b_mm) = (60.0, 180.0);
    let path = record(
        dir.path(),
        "band",
        &scenario(&[
            (0.0, a_mm, 0.0, 0.0),
            (0.5, a_mm, 0.0, 0.0),
            (6.5, b_mm, 0.0, 0.0),
            (7.0, b_mm, 0.0, 0.0),
        ]),
    );
    let a = s.recording(&path, None).unwrap();
    assert!(a.complete, "{:?}", a.missing);
    // the band: from where the first view's frustum meets the wall to where the last view's
    // line of sight is legible_deg from face-on (z = r tan 70°, 29 mm away: nearer than
    // legible_mm), each angle φ around the axis with its own near edge
    let p = a.params;
    let (z0, z1) = (tip_at(b, a_mm).z, tip_at(b, b_mm).z);
    let far = TUBE_R * p.legible_deg.to_radians().tan();
    assert!(TUBE_R.hypot(far) < p.legible_mm);
    let tx = (120f64.to_radians() / 2.0).tan();
    let ty = tx * o.height as f64 / o.width as f64;
    let n = 3600;
    let mean_len = (0..n)
        .map(|k| {
            let phi = std::f64::consts::TAU * (k as f64 + 0.5) / n as f64;
            let rho = (tx / phi.cos().abs()).min(ty / phi.sin().abs());
            let near = TUBE_R / rho;
            // the scope travels along +z or −z, whichever end the centre line starts at
            let d = (z1 - z0).signum();
            let (lo, hi) = (z0 + d * near, z1 + d * far);
            (lo.max(hi).min(TUBE_LEN) - lo.min(hi).max(0.0)).max(0.0)
        })
        .sum::<f64>()
        / n as f64;
    let want = mean_len / TUBE_LEN;
    let got = a.coverage["stomach"].fraction;
    eprintln!(
        "band: seen {got:.4}, the geometry says {want:.4} ({:+.2} %)",
        (got / want - 1.0) * 100.0
    );
    assert!(
        (got - want).abs() <= 0.02 * want,
        "seen {got:.4} of the tube, the band is {want:.4} ({:+.2} %)",
        (got / want - 1.0) * 100.0
    );
    // nothing else happened: no retroflexion, no red-out, no contact, a straight path
    assert!(!a.retroflexion.done);
    assert!(a.retroflexion.max_bend_deg < 1.0);
    assert_eq!(a.time.redout_s, Some(0.0));
    assert_eq!(a.time.contact_s, 0.0);
    assert!(
        (a.time.path_mm - (z1 - z0).abs()).abs() < 0.5,
        "{}",
        a.time.path_mm
    );
    assert!((a.time.total_s - 7.0).abs() < 0.002);
}

#[test]
fn a_session_in_red_out_for_two_seconds_reports_two_seconds() {
    let b = tube();
    let o = at(50.0, 80, 64);
    let Some(mut s) = assessing(b, o) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    // on the axis, then the head bent 80° right into the wall for 2 s (the lens past it),
    // then straight again; the knob turns in a millisecond
    let path = record(
        dir.path(),
        "redout",
        &scenario(&[
            (0.0, 120.0, 0.0, 0.0),
            (1.0, 120.0, 0.0, 0.0),
            (1.001, 120.0, 0.0, 80.0),
            (3.0, 120.0, 0.0, 80.0),
            (3.001, 120.0, 0.0, 0.0),
            (5.0, 120.0, 0.0, 0.0),
        ]),
    );
    let a = s.recording(&path, None).unwrap();
    eprintln!(
        "red-out {:?} s, contact {:.3} s, max force {:.2} N",
        a.time.redout_s, a.time.contact_s, a.forces.max_n
    );
    assert!(
        (a.time.redout_s.unwrap() - 2.0).abs() <= 1.0 / o.fps + 1e-9,
        "red-out {:?} s",
        a.time.redout_s
    );
    // the head against the wall the same two seconds: contact, and a force past comfort
    assert!(
        (a.time.contact_s - 2.0).abs() < 0.05,
        "{}",
        a.time.contact_s
    );
    assert!(a.forces.max_n > a.forces.comfort_n);
    assert!(!a.retroflexion.done);
    // the timeline says when: red from 1 s to 3 s, not before or after
    for r in &a.timeline {
        if r.t_s < 0.9 || r.t_s > 3.2 {
            assert!(!r.redout, "red at {:.1} s", r.t_s);
        }
        if (1.2..2.9).contains(&r.t_s) {
            assert!(r.redout && r.contact, "not red at {:.1} s", r.t_s);
        }
    }
}

#[test]
fn a_session_that_reaches_the_pylorus_does_so_when_the_scope_model_says() {
    let b = phantom();
    // the other numbers only: no coverage needed for the times
    let mut s = Assessing::with_scene(
        cfg(),
        b.clone(),
        "test".into(),
        Options {
            fps: 0.0,
            ..Default::default()
        },
    );
    let dir = tempfile::tempdir().unwrap();
    let len = b.meta.centerline.length_mm();
    // 300 mm to the line's end in 10 s, straight: 10 ms a tenth of a millimetre
    let (from, to) = (300.0, len + 20.0);
    let path = record(
        dir.path(),
        "pylorus",
        &scenario(&[
            (0.0, from, 0.0, 0.0),
            (10.0, to, 0.0, 0.0),
            (10.5, to, 0.0, 0.0),
        ]),
    );
    let a = s.recording(&path, None).unwrap();
    let m = s.anatomy.marks;
    assert!(m.pylorus_known && m.junction_known);
    // where the scope model first puts the tip within 20 mm of the pylorus
    let first = (0..)
        .map(|k| from + k as f64 * 0.01)
        .find(|ins| tip_at(b, *ins).distance(m.pylorus) <= 20.0 || *ins > to)
        .unwrap();
    let want = (first - from) / (to - from) * 10.0;
    let got = a.landmarks.pylorus_s.expect("the pylorus is reached");
    eprintln!("pylorus at {got:.4} s, the scope model says {want:.4} s");
    assert!(
        (got - want).abs() < 0.003,
        "at {got:.4} s, the model says {want:.4} s"
    );
    assert_eq!(a.time.to_pylorus_s, Some(got));
    // the Z-line and the stomach were passed before the ramp began
    assert_eq!(a.landmarks.zline_s, Some(0.0));
    assert!(a.landmarks.stomach_s.is_some());
    assert!(!a.retroflexion.done);
    assert!(
        a.missing
            .iter()
            .any(|m| m.contains("coverage not measured"))
    );
    // and what was not measured is not reported as zero
    assert!(a.coverage.is_empty() && a.time.redout_s.is_none());
    assert!(!a.retroflexion.cardia_inspected);
}

#[test]
fn the_tour_sampled_at_20_and_60_views_a_second_sees_the_same_within_one_percent() {
    let b = phantom();
    let dir = tempfile::tempdir().unwrap();
    let sc = endobridge_sim::builtin("tour").unwrap();
    let path = dir.path().join("tour.mcap");
    endobridge::session::write_rx(
        &path,
        &endobridge::session::SessionInfo {
            calibration_toml:
                toml::to_string(&endobridge::rig::calibration::Calibration::example()).unwrap(),
            scene_hash: String::new(),
        },
        &sc.chunks(usize::MAX),
    )
    .unwrap();
    let run = |fps: f64| -> Option<Assessment> {
        let mut s = assessing(
            b,
            Options {
                fps,
                ..Default::default()
            },
        )?;
        Some(s.recording(&path, None).unwrap())
    };
    let Some(a20) = run(20.0) else { return };
    let a60 = run(60.0).unwrap();
    assert!(a60.sampling.frames >= 3 * a20.sampling.frames - 3);
    for k in ["oesophagus", "stomach"] {
        let (x, y) = (a20.coverage[k].fraction, a60.coverage[k].fraction);
        eprintln!("{k}: {x:.4} at 20/s, {y:.4} at 60/s");
        assert!(y > 0.05, "{k}: {y}");
        // within one percentage point of coverage
        assert!((x - y).abs() <= 0.01, "{k}: {x:.4} at 20/s, {y:.4} at 60/s");
    }
    // the tour: the Z-line, the stomach, a retroflexion, one touch of the oesophagus
    assert!(a20.landmarks.zline_s.unwrap() < a20.landmarks.stomach_s.unwrap());
    assert!(a20.retroflexion.done && a20.retroflexion.max_bend_deg > 200.0);
    assert_eq!(a20.landmarks.pylorus_s, None);
    assert!(a20.time.contact_s > 0.5 && a20.forces.max_n > 0.0);
    // the parts the phantom has, each with some area, the fundus included
    let anatomy = endobridge::assess::Anatomy::of(b);
    for p in [
        Part::Oesophagus,
        Part::Cardia,
        Part::Fundus,
        Part::Body,
        Part::Antrum,
    ] {
        assert!(
            anatomy.total_mm2[p as usize] > 500.0,
            "{p:?}: {:?}",
            anatomy.total_mm2
        );
    }
}

#[test]
fn a_damaged_recording_gives_a_report_that_says_what_is_missing_never_a_panic() {
    let b = tube();
    let o = at(10.0, 64, 52);
    let mut s = Assessing::with_scene(cfg(), b.clone(), "test".into(), o);
    let dir = tempfile::tempdir().unwrap();
    let path = record(
        dir.path(),
        "whole",
        &scenario(&[(0.0, 60.0, 0.0, 0.0), (4.0, 200.0, 0.0, 0.0)]),
    );
    let whole = std::fs::read(&path).unwrap();
    let clean = s.recording(&path, None).unwrap();
    assert_eq!(clean.complete, s.adapter().is_some(), "{:?}", clean.missing);
    let n = whole.len();
    let mut cases: Vec<(&str, Vec<u8>)> = vec![
        ("cut at 90 %", whole[..n * 9 / 10].to_vec()),
        ("cut at 50 %", whole[..n / 2].to_vec()),
        ("cut at 3 %", whole[..n * 3 / 100].to_vec()),
    ];
    for (what, at) in [
        ("bytes flipped at 40 %", 0.4),
        ("bytes flipped at 70 %", 0.7),
    ] {
        let mut d = whole.clone();
        let k = (n as f64 * at) as usize;
        for v in &mut d[k..k + 64] {
            *v ^= 0x5a;
        }
        cases.push((what, d));
    }
    let mut zeroed = whole.clone();
    zeroed[n / 3..n / 3 + 20_000].fill(0);
    cases.push(("20 kB zeroed", zeroed));
    for (what, bytes) in cases {
        let p = dir.path().join("damaged.mcap");
        std::fs::write(&p, &bytes).unwrap();
        let a = match s.recording(&p, None) {
            Ok(a) => a,
            // cut before its first complete chunk: nothing left to assess, and it says why
            Err(e) if what == "cut at 3 %" => {
                let e = format!("{e:#}");
                assert!(e.contains("cut short") && e.contains("damaged.mcap"), "{e}");
                continue;
            }
            Err(e) => panic!("{what}: {e:#}"),
        };
        assert!(
            !a.complete && !a.missing.is_empty(),
            "{what}: says nothing missing"
        );
        assert!(a.time.total_s <= clean.time.total_s + 1e-9, "{what}");
        // the page is written for it too
        let out = dir.path().join("out");
        let files = endobridge::assess::page::write_report(&a, &s.anatomy, &a.seen, &p, &out)
            .unwrap_or_else(|e| panic!("{what}: {e:#}"));
        let html = std::fs::read_to_string(&files[2]).unwrap();
        assert!(html.contains("Missing or damaged"), "{what}");
        let json: Assessment = serde_json::from_slice(&std::fs::read(&files[0]).unwrap()).unwrap();
        assert_eq!(json.missing, a.missing);
    }
    // what is no recording at all is an error that says so, not a panic
    for (what, bytes) in [
        ("empty", Vec::new()),
        ("not MCAP", b"hello, this is not a recording".to_vec()),
        ("the magic alone", whole[..8].to_vec()),
    ] {
        let p = dir.path().join("junk.mcap");
        std::fs::write(&p, &bytes).unwrap();
        match s.recording(&p, None) {
            Err(e) => assert!(e.to_string().contains("junk.mcap"), "{what}: {e:#}"),
            Ok(a) => assert!(!a.complete && !a.missing.is_empty(), "{what}"),
        }
    }
    assert!(s.recording(&dir.path().join("absent.mcap"), None).is_err());
}

#[test]
fn the_id_buffer_drawing_only_the_wall_within_reach_loses_no_legible_pixel() {
    use endobridge::assess::{LEGIBLE, NEAR, OUTSIDE};
    use endobridge::render::idbuffer::{IdBuffer, IdLimits};
    let b = phantom();
    let mut ids = match IdBuffer::new(b, 96, 80, IdLimits::default()) {
        Ok(i) => i,
        Err(e) => {
            assert!(!require_gpu(), "{e}");
            return;
        }
    };
    let mut scope =
        endobridge::scope::Endoscope::new(cfg().file.scope, &b.meta.centerline, b.meta.junction_mm);
    let (mut drawn, mut legible) = (0u64, 0u64);
    for k in 0..40 {
        // down the oesophagus, into the stomach, bent every way, retroflexed
        let input = endobridge::rig::calibration::ScopeInput {
            insertion_mm: 40.0 + 16.0 * k as f64,
            roll_rad: 0.7 * k as f64,
            bend_ud_rad: ((k % 7) as f64 - 2.0) * 0.6,
            bend_lr_rad: ((k % 5) as f64 - 2.0) * 0.4,
            buttons: 0,
        };
        let pose = scope.pose(&input);
        ids.culling = true;
        let near = ids.view(&pose.world_from_tip).unwrap();
        drawn += ids.drawn as u64;
        ids.culling = false;
        let all = ids.view(&pose.world_from_tip).unwrap();
        // every legible or too-near pixel the same, and the same triangle
        for (a, b) in near.iter().zip(&all) {
            let keep = |v: u32| {
                if v & (LEGIBLE | NEAR) != 0 {
                    v & !OUTSIDE
                } else {
                    0
                }
            };
            assert_eq!(keep(*a), keep(*b), "view {k}");
        }
        legible += all.iter().filter(|v| *v & LEGIBLE != 0).count() as u64;
    }
    assert!(legible > 10_000, "{legible} legible pixels in 40 views");
    // and most of the wall is not drawn
    let share = drawn as f64 / (40.0 * ids.corners() as f64);
    assert!(share < 0.25, "{:.1} % of the wall drawn", share * 100.0);
}

#[test]
fn endobridge_report_over_a_directory_writes_each_report_and_one_table_and_names_what_failed() {
    use std::process::Command;
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // a small tube as a mesh file, and a daemon configuration with its cache
    let (rings, seg) = (100usize, 32usize);
    let mut off = format!("OFF\n{} {} 0\n", (rings + 1) * seg, rings * seg * 2);
    for k in 0..=rings {
        for j in 0..seg {
            let a = std::f64::consts::TAU * j as f64 / seg as f64;
            off.push_str(&format!(
                "{} {} {}\n",
                10.0 * a.cos(),
                10.0 * a.sin(),
                k as f64
            ));
        }
    }
    let q = |k: usize, j: usize| k * seg + j % seg;
    for k in 0..rings {
        for j in 0..seg {
            off.push_str(&format!("3 {} {} {}\n", q(k, j), q(k + 1, j), q(k, j + 1)));
            off.push_str(&format!(
                "3 {} {} {}\n",
                q(k, j + 1),
                q(k + 1, j),
                q(k + 1, j + 1)
            ));
        }
    }
    std::fs::write(d.join("tube.off"), off).unwrap();
    std::fs::write(
        d.join("d.toml"),
        "[scene]\nsource = \"tube.off\"\ncache = \"tube.ebscene\"\n",
    )
    .unwrap();
    let sessions = d.join("sessions");
    std::fs::create_dir_all(&sessions).unwrap();
    record(
        &sessions,
        "a",
        &scenario(&[(0.0, 40.0, 0.0, 0.0), (2.0, 80.0, 0.0, 0.0)]),
    );
    record(
        &sessions,
        "b",
        &scenario(&[(0.0, 40.0, 0.0, 0.0), (1.0, 40.0, 0.0, 70.0)]),
    );
    std::fs::write(sessions.join("c.mcap"), b"not a recording").unwrap();
    std::fs::write(
        sessions.join("notes.txt"),
        b"not a recording either, and not looked at",
    )
    .unwrap();
    let out = d.join("reports");
    let report = |extra: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_endobridge"))
            .arg("report")
            .arg(&sessions)
            .args(["--config", d.join("d.toml").to_str().unwrap()])
            .args(["--out", out.to_str().unwrap()])
            .args(["--fps", "5", "--id-width", "48", "--id-height", "40"])
            .args(extra)
            .env_remove("RUST_BACKTRACE")
            .output()
            .unwrap()
    };
    let r = report(&[]);
    let (stdout, stderr) = (
        String::from_utf8_lossy(&r.stdout).into_owned(),
        String::from_utf8_lossy(&r.stderr).into_owned(),
    );
    // one recording could not be assessed: exit 1, its name and why, the others reported
    assert_eq!(r.status.code(), Some(1), "{stdout}{stderr}");
    assert!(
        stderr.contains("c.mcap") && stderr.contains("not an MCAP"),
        "{stderr}"
    );
    assert!(!stderr.contains("panicked"), "{stderr}");
    for s in ["a", "b"] {
        for e in ["json", "png", "html"] {
            assert!(
                out.join(format!("{s}.{e}")).exists(),
                "{s}.{e}\n{stdout}{stderr}"
            );
        }
    }
    assert!(!out.join("c.json").exists());
    let table = std::fs::read_to_string(out.join("summary.csv")).unwrap();
    let rows: Vec<&str> = table.lines().collect();
    assert_eq!(rows.len(), 4, "{table}");
    assert!(rows[0].starts_with("file,complete,missing,duration_s,seen_oesophagus"));
    assert!(
        rows[3].contains("c.mcap") && rows[3].contains("not an MCAP"),
        "{table}"
    );
    // the bent session touched the wall, the straight one did not
    let col = |row: &str, name: &str| -> String {
        let k = endobridge::assess::page::CSV_COLUMNS
            .iter()
            .position(|c| *c == name)
            .unwrap();
        row.split(',').nth(k).unwrap().to_string()
    };
    assert_eq!(col(rows[1], "contact_s"), "0.000");
    assert!(
        col(rows[2], "contact_s").parse::<f64>().unwrap() > 0.1,
        "{table}"
    );
    // again: the reports are up to date and reused, the table the same
    let again = report(&[]);
    let said = String::from_utf8_lossy(&again.stdout);
    assert_eq!(said.matches("(up to date)").count(), 2, "{said}");
    assert_eq!(
        std::fs::read_to_string(out.join("summary.csv")).unwrap(),
        table
    );
    // another scene (its thresholds changed): the reports are made again, with the new ones
    std::fs::write(
        d.join("scene.toml"),
        "[mesh]\npath = \"tube.off\"\n[textures]\nsize = 16\n[effects]\nenabled = [\"lapped-blending\"]\n[assessment]\ncomfort_n = 0.25\n",
    )
    .unwrap();
    std::fs::write(
        d.join("d.toml"),
        "[scene]\nsource = \"scene.toml\"\ncache = \"tube2.ebscene\"\n",
    )
    .unwrap();
    let changed = report(&[]);
    let said = String::from_utf8_lossy(&changed.stdout);
    assert_eq!(changed.status.code(), Some(1), "{said}");
    assert_eq!(said.matches("(up to date)").count(), 0, "{said}");
    let b: Assessment =
        serde_json::from_slice(&std::fs::read(out.join("b.json")).unwrap()).unwrap();
    assert_eq!(b.forces.comfort_n, 0.25);
    // bad options are said before anything is done, naming the option
    for (args, says) in [
        (&["--fps", "-3"][..], "--fps -3"),
        (&["--fps", "nan"][..], "--fps NaN"),
        (&["--id-width", "0"][..], "--id-width 0"),
        (&["--id-height", "5000"][..], "--id-height 5000"),
    ] {
        let bad = Command::new(env!("CARGO_BIN_EXE_endobridge"))
            .arg("report")
            .arg(&sessions)
            .args(["--config", d.join("d.toml").to_str().unwrap()])
            .args(args)
            .output()
            .unwrap();
        let e = String::from_utf8_lossy(&bad.stderr);
        assert!(!bad.status.success() && e.contains(says), "{args:?}: {e}");
    }
    let file = d.join("a-file");
    std::fs::write(&file, b"x").unwrap();
    let bad = Command::new(env!("CARGO_BIN_EXE_endobridge"))
        .args([
            "report",
            sessions.to_str().unwrap(),
            "--out",
            file.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    let e = String::from_utf8_lossy(&bad.stderr);
    assert!(e.contains("is a file, not a directory"), "{e}");
    assert_eq!(std::fs::read(&file).unwrap(), b"x");
    // the table on stdout is the table alone (what is said goes to stderr)
    let csv = report(&["--csv", "-"]);
    let text = String::from_utf8_lossy(&csv.stdout);
    assert!(text.starts_with("file,complete,"), "{text}");
    assert_eq!(text.lines().count(), 4, "{text}");
    // two recordings with one report's name: refused before anything is done
    let twin = d.join("twin");
    std::fs::create_dir_all(&twin).unwrap();
    std::fs::copy(sessions.join("a.mcap"), twin.join("a.mcap")).unwrap();
    let both = Command::new(env!("CARGO_BIN_EXE_endobridge"))
        .arg("report")
        .arg(sessions.join("a.mcap"))
        .arg(twin.join("a.mcap"))
        .args(["--out", d.join("both").to_str().unwrap()])
        .output()
        .unwrap();
    let e = String::from_utf8_lossy(&both.stderr);
    assert!(
        !both.status.success() && e.contains("would both be reported as"),
        "{e}"
    );
    assert!(!d.join("both").exists());
    // a raw stream with nothing of the rig in it is no recording: an error naming it
    for (name, bytes) in [("empty.bin", Vec::new()), ("noise.bin", vec![0x5au8; 5000])] {
        let p = d.join(name);
        std::fs::write(&p, &bytes).unwrap();
        let r = Command::new(env!("CARGO_BIN_EXE_endobridge"))
            .arg("report")
            .arg(&p)
            .args(["--config", d.join("d.toml").to_str().unwrap(), "--fps", "0"])
            .output()
            .unwrap();
        let e = String::from_utf8_lossy(&r.stderr);
        assert!(!r.status.success() && e.contains(name), "{name}: {e}");
        assert!(!d.join(name.replace(".bin", ".json")).exists());
    }
}

#[test]
fn the_kubernetes_job_reports_the_recording_of_its_index() {
    use std::process::Command;
    let manifest = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("deploy/report-job.yaml"),
    )
    .unwrap();
    assert!(manifest.contains("completionMode: Indexed"));
    // the container's script, as the manifest gives it (a folded YAML scalar: one line)
    let script: String = {
        let lines: Vec<&str> = manifest.lines().collect();
        let k = lines
            .iter()
            .position(|l| l.trim() == "- >-")
            .expect("the script");
        lines[k + 1..]
            .iter()
            .take_while(|l| l.starts_with("              "))
            .map(|l| l.trim())
            .collect::<Vec<_>>()
            .join(" ")
    };
    assert!(script.contains("JOB_COMPLETION_INDEX"), "{script}");
    // run it as pod 1 would, with the volume and the configuration in a temporary folder and
    // the binary built here
    let dir = tempfile::tempdir().unwrap();
    let vol = dir.path().join("sessions");
    std::fs::create_dir_all(&vol).unwrap();
    let a = record(
        &vol,
        "first",
        &scenario(&[(0.0, 60.0, 0.0, 0.0), (1.0, 90.0, 0.0, 0.0)]),
    );
    let b = record(
        &vol,
        "second",
        &scenario(&[(0.0, 60.0, 0.0, 0.0), (1.0, 70.0, 0.0, 0.0)]),
    );
    std::fs::write(
        vol.join("list.txt"),
        format!("{}\n{}\n", a.display(), b.display()),
    )
    .unwrap();
    std::fs::write(
        dir.path().join("d.toml"),
        "[scene]\nsource = \"phantom\"\ntriangles = 5000\n",
    )
    .unwrap();
    assert!(
        script.contains("--config /etc/endobridge/endobridge.toml"),
        "{script}"
    );
    let script = script
        .replace("/sessions", vol.to_str().unwrap())
        .replace(
            "/etc/endobridge/endobridge.toml",
            dir.path().join("d.toml").to_str().unwrap(),
        )
        .replace(
            "/usr/bin/endobridge report",
            &format!("{} report --fps 2", env!("CARGO_BIN_EXE_endobridge")),
        );
    let r = Command::new("sh")
        .args(["-c", &script])
        .env("JOB_COMPLETION_INDEX", "1")
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    assert!(vol.join("reports/second.json").exists());
    assert!(!vol.join("reports/first.json").exists());
    // an index past the list fails its pod, naming nothing done
    let r = Command::new("sh")
        .args(["-c", &script])
        .env("JOB_COMPLETION_INDEX", "5")
        .output()
        .unwrap();
    assert!(!r.status.success());
}

#[test]
fn a_session_in_the_bodyparts3d_stomach_is_assessed_without_an_oesophagus() {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../shared/data/bodyparts3d/FMA7148_Stomach.obj");
    if !p.exists() {
        eprintln!("{}: not here, skipped", p.display());
        return;
    }
    let mut sc = Scene::from_source(&p.to_string_lossy(), None, Path::new(".")).unwrap();
    sc.file.textures.size = 16;
    let b = scene::bake(&sc, &Silent).unwrap();
    let Some(mut s) = assessing(&b, Options::default()) else {
        return;
    };
    let len = b.meta.centerline.length_mm();
    let dir = tempfile::tempdir().unwrap();
    // in from the line's start to its end, back, and a retroflexion in the middle
    let path = record(
        dir.path(),
        "stomach",
        &scenario(&[
            (0.0, 30.0, 0.0, 0.0),
            (6.0, len + 30.0, 0.0, 0.0),
            (9.0, len * 0.6, 0.0, 0.0),
            (11.0, len * 0.6, 200.0, 0.0),
            (13.0, len * 0.6, 200.0, 0.0),
        ]),
    );
    let a = s.recording(&path, None).unwrap();
    let m = s.anatomy.marks;
    // a stomach alone: no junction, no pylorus known (the line's ends stand for them)
    assert!(!m.junction_known && !m.pylorus_known);
    assert!(!a.coverage.contains_key("oesophagus"));
    assert_eq!(s.anatomy.total_mm2[Part::Oesophagus as usize], 0.0);
    assert!(a.landmarks.zline_s.is_none() && !a.landmarks.in_scene.contains(&"zline".into()));
    let st = a.coverage["stomach"];
    assert!(st.fraction > 0.2 && st.fraction <= 1.0, "{st:?}");
    assert!(
        a.landmarks.pylorus_s.is_some_and(|t| t < 6.5),
        "{:?}",
        a.landmarks
    );
    assert!(a.retroflexion.done, "{:?}", a.retroflexion);
    // the page draws the stomach alone
    let files =
        endobridge::assess::page::write_report(&a, &s.anatomy, &a.seen, &path, dir.path()).unwrap();
    let png = image::open(&files[1]).unwrap().to_rgba8();
    assert_eq!(png.dimensions(), (1280, 960));
}
