//! Recordings an engineer opens in Foxglove (issue 24): `endobridge replay FILE --export
//! OUT.mcap` writes the viewable copy of a recording, read back here with the mcap crate (the
//! MCAP project's own Rust reader) and every Foxglove message decoded as the SDK's type
//! against the schema in the file; the copy replays to the same contacts.

use foxglove::schemas::{CompressedImage, FrameTransform, SceneUpdate};
use prost::Message;
use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;

fn endobridge() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_endobridge"));
    c.env_remove("RUST_BACKTRACE");
    c
}

fn fixture(name: &str) -> String {
    format!("{}/tests/fixtures/{name}", env!("CARGO_MANIFEST_DIR"))
}

/// (topic → (schema name, schema encoding, message encoding, messages' data)).
type Channels = BTreeMap<String, (String, String, String, Vec<Vec<u8>>)>;

fn channels(path: &Path) -> Channels {
    let bytes = std::fs::read(path).unwrap();
    let mut out: Channels = BTreeMap::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let (name, enc) = m
            .channel
            .schema
            .as_ref()
            .map(|s| (s.name.clone(), s.encoding.clone()))
            .unwrap_or_default();
        out.entry(m.channel.topic.clone())
            .or_insert((name, enc, m.channel.message_encoding.clone(), Vec::new()))
            .3
            .push(m.data.to_vec());
    }
    out
}

fn digest(out: &str) -> String {
    out.split("contact digest ")
        .nth(1)
        .and_then(|s| s.split(',').next())
        .unwrap_or_default()
        .to_string()
}

#[test]
fn an_exported_recording_holds_foxglove_schemas_and_replays_the_same() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("wall_push.mcap");
    // the camera only where there is an adapter to render it
    let gpu = std::env::var_os("ENDOBRIDGE_REQUIRE_GPU").is_some();
    let mut cmd = endobridge();
    cmd.args(["replay", &fixture("wall_push.bin"), "--export"])
        .arg(&out);
    if gpu {
        cmd.args(["--camera-hz", "5", "--width", "160", "--height", "128"]);
    }
    let r = cmd.output().unwrap();
    let text = String::from_utf8_lossy(&r.stdout);
    assert!(
        r.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&r.stderr)
    );
    assert!(
        text.contains("exported") && text.contains("open it in Foxglove"),
        "{text}"
    );
    let ch = channels(&out);
    // Foxglove's well-known schemas, protobuf, with the SDK's descriptor sets
    for (topic, schema) in [
        ("/scope/world_from_tip", "foxglove.FrameTransform"),
        ("/scope/tube", "foxglove.SceneUpdate"),
        ("/contact/force", "foxglove.SceneUpdate"),
        ("/scene/wall", "foxglove.SceneUpdate"),
    ] {
        let (name, enc, msg_enc, data) = &ch[topic];
        assert_eq!(
            (name.as_str(), enc.as_str(), msg_enc.as_str()),
            (schema, "protobuf", "protobuf")
        );
        assert!(!data.is_empty(), "{topic}");
    }
    // 2.5 s of session at 30 Hz: 75 tips, tubes and forces
    let tips: Vec<FrameTransform> = ch["/scope/world_from_tip"]
        .3
        .iter()
        .map(|d| FrameTransform::decode(&d[..]).unwrap())
        .collect();
    assert!((74..=76).contains(&tips.len()), "{}", tips.len());
    assert!(
        tips.iter()
            .all(|t| t.parent_frame_id == "world" && t.child_frame_id == "tip")
    );
    // the scope is inside the phantom: metres, a few tenths from the scene's origin at most
    assert!(tips.iter().all(|t| {
        let p = t.translation.unwrap();
        (p.x * p.x + p.y * p.y + p.z * p.z).sqrt() < 1.0
    }));
    let times: Vec<u64> = tips
        .iter()
        .map(|t| {
            let s = t.timestamp.unwrap();
            s.sec() as u64 * 1_000_000_000 + s.nsec() as u64
        })
        .collect();
    assert!(times.windows(2).all(|w| w[1] > w[0]), "timestamps grow");
    for d in &ch["/scope/tube"].3 {
        let u = SceneUpdate::decode(&d[..]).unwrap();
        assert!(
            u.entities[0]
                .lines
                .iter()
                .all(|l| (l.thickness - 0.009).abs() < 1e-9)
        );
    }
    // the wall push presses on the wall: an arrow while in contact, at most 3 N (30 mm)
    let arrows: Vec<f64> = ch["/contact/force"]
        .3
        .iter()
        .filter_map(|d| {
            let u = SceneUpdate::decode(&d[..]).unwrap();
            u.entities
                .first()
                .map(|e| e.arrows[0].shaft_length + e.arrows[0].head_length)
        })
        .collect();
    assert!(arrows.len() > 40, "{}", arrows.len());
    assert!(
        arrows.iter().all(|&l| l > 0.0 && l <= 0.030 + 1e-9),
        "{arrows:?}"
    );
    // the wall once, decimated to the default 20,000 triangles
    let walls = &ch["/scene/wall"].3;
    assert_eq!(walls.len(), 1);
    let w = SceneUpdate::decode(&walls[0][..]).unwrap();
    let t = &w.entities[0].triangles[0];
    assert!(
        (15_000..=20_000).contains(&(t.indices.len() / 3)),
        "{}",
        t.indices.len() / 3
    );
    assert!(t.indices.iter().all(|&i| (i as usize) < t.points.len()));
    // the plots' state beside each tip, in mm, degrees and N, with the force's two lines:
    // the phantom's comfort (the [assessment] default, 1.5 N) and [force] max_force_n (3 N)
    let (name, enc, msg_enc, _) = &ch["/scope/state"];
    assert_eq!(
        (name.as_str(), enc.as_str(), msg_enc.as_str()),
        ("endobridge.ScopeState", "jsonschema", "json")
    );
    let states: Vec<serde_json::Value> = ch["/scope/state"]
        .3
        .iter()
        .map(|d| serde_json::from_slice(d).unwrap())
        .collect();
    assert_eq!(states.len(), tips.len());
    // the bending section's base beside each tip, in `world`, behind the tip by at most the
    // bending section's length (the default scope's: 30 mm; shorter when bent)
    let bases: Vec<FrameTransform> = ch["/scope/world_from_base"]
        .3
        .iter()
        .map(|d| FrameTransform::decode(&d[..]).unwrap())
        .collect();
    assert_eq!(bases.len(), tips.len());
    for (b, t) in bases.iter().zip(&tips) {
        assert_eq!(
            (b.parent_frame_id.as_str(), b.child_frame_id.as_str()),
            ("world", "base")
        );
        assert_eq!(b.timestamp, t.timestamp);
        let (p, q) = (b.translation.unwrap(), t.translation.unwrap());
        let d = ((p.x - q.x).powi(2) + (p.y - q.y).powi(2) + (p.z - q.z).powi(2)).sqrt();
        assert!(
            d > 0.005 && d <= 0.030 + 1e-9,
            "{d} m from the base to the tip"
        );
    }
    for v in &states {
        assert_eq!(
            (v["comfort_n"].as_f64(), v["max_force_n"].as_f64()),
            (Some(1.5), Some(3.0))
        );
        let f = v["force_n"].as_f64().unwrap();
        assert!((0.0..=3.0).contains(&f), "{v}");
        if v["in_contact"] == false {
            assert_eq!((v["depth_mm"].as_f64(), f), (Some(0.0), 0.0), "{v}");
        }
        assert!(v["insertion_mm"].as_f64().unwrap() > 0.0, "{v}");
    }
    assert!(
        states.iter().any(|v| v["force_n"].as_f64().unwrap() > 1.5),
        "the wall push goes past the comfort line"
    );
    // the link's counters once a second of the session (2.5 s: at 0, 1 and 2 s), growing
    let links: Vec<serde_json::Value> = ch["/rig/link"]
        .3
        .iter()
        .map(|d| serde_json::from_slice(d).unwrap())
        .collect();
    assert_eq!(links.len(), 3, "{links:?}");
    assert!(
        links
            .windows(2)
            .all(|w| w[1]["samples"].as_u64() > w[0]["samples"].as_u64()),
        "{links:?}"
    );
    assert_eq!(ch["/rig/link"].0, "endobridge.LinkCounters");
    // endobridge's own channels beside them: the samples and the answers, every one
    assert_eq!(ch["/rig/sample"].3.len(), 2500);
    assert_eq!(ch["/rig/contact"].3.len(), 2500);
    if gpu {
        let (name, ..) = &ch["/scope/camera"];
        assert_eq!(name, "foxglove.CompressedImage");
        let cams: Vec<CompressedImage> = ch["/scope/camera"]
            .3
            .iter()
            .map(|d| CompressedImage::decode(&d[..]).unwrap())
            .collect();
        assert!((12..=14).contains(&cams.len()), "{}", cams.len());
        for c in &cams {
            assert_eq!((c.format.as_str(), c.frame_id.as_str()), ("jpeg", "tip"));
            let img = image::load_from_memory(&c.data).unwrap();
            assert_eq!((img.width(), img.height()), (160, 128));
        }
    }
    // the copy replays to the same contacts as the recording
    let replayed = |p: &str| {
        let r = endobridge().args(["replay", p]).output().unwrap();
        assert!(r.status.success());
        digest(&String::from_utf8_lossy(&r.stdout))
    };
    let (a, b) = (
        replayed(&fixture("wall_push.bin")),
        replayed(out.to_str().unwrap()),
    );
    assert!(!a.is_empty());
    assert_eq!(a, b);
}

#[test]
fn an_export_that_is_no_mcap_or_the_recording_itself_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let rec = dir.path().join("r.bin");
    std::fs::copy(fixture("wall_push.bin"), &rec).unwrap();
    for (out, says) in [
        (dir.path().join("x.png"), "give a path ending in .mcap"),
        (rec.clone(), "give a path ending in .mcap"),
    ] {
        let r = endobridge()
            .args(["replay", rec.to_str().unwrap(), "--export"])
            .arg(&out)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&r.stderr);
        assert!(!r.status.success() && err.contains(says), "{err}");
    }
    // an .mcap recording exported onto itself is refused and left as it was
    let mcap = dir.path().join("r.mcap");
    assert!(
        endobridge()
            .args(["replay", rec.to_str().unwrap(), "--export"])
            .arg(&mcap)
            .output()
            .unwrap()
            .status
            .success()
    );
    let before = std::fs::read(&mcap).unwrap();
    let r = endobridge()
        .args(["replay", mcap.to_str().unwrap(), "--export"])
        .arg(&mcap)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(
        !r.status.success() && err.contains("the recording being replayed"),
        "{err}"
    );
    assert_eq!(std::fs::read(&mcap).unwrap(), before);
    // a rate that is no number
    let r = endobridge()
        .args([
            "replay",
            rec.to_str().unwrap(),
            "--camera-hz",
            "nan",
            "--export",
        ])
        .arg(dir.path().join("y.mcap"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(!r.status.success() && err.contains("--camera-hz"), "{err}");
}

#[test]
fn a_recording_replayed_on_another_scene_is_warned_about() {
    // the export records the scene it was made on (the built-in phantom's hash)
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("r.mcap");
    let r = endobridge()
        .args([
            "replay",
            &fixture("wall_push.bin"),
            "--export-hz",
            "0",
            "--export",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let same = endobridge()
        .args(["replay", out.to_str().unwrap()])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&same.stderr);
    assert!(
        same.status.success() && !err.contains("another scene"),
        "{err}"
    );
    // a configuration whose phantom is smaller: another scene
    let cfg = dir.path().join("small.toml");
    std::fs::write(&cfg, "[scene]\nsource = \"phantom\"\ntriangles = 20000\n").unwrap();
    let other = endobridge()
        .args(["replay", out.to_str().unwrap(), "--config"])
        .arg(&cfg)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&other.stderr);
    assert!(other.status.success(), "{err}");
    assert!(
        err.contains("was recorded on another scene") && err.contains("small.toml"),
        "{err}"
    );
}

/// docs/foxglove-layout.json, the layout the README tells an engineer to import: every panel
/// of its mosaic is configured and every configured panel placed; every topic a panel reads
/// is one a recording (and the live server) holds; every plotted field is in its channel's
/// schema; the 3D panel follows the tip's frame.
#[test]
fn the_shipped_layout_reads_only_what_a_session_holds() {
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/foxglove-layout.json"),
    )
    .unwrap();
    let l: serde_json::Value = serde_json::from_str(&text).unwrap();
    fn leaves(n: &serde_json::Value, out: &mut Vec<String>) {
        match n {
            serde_json::Value::String(s) => out.push(s.clone()),
            _ => {
                assert!(
                    matches!(n["direction"].as_str(), Some("row" | "column")),
                    "{n}"
                );
                leaves(&n["first"], out);
                leaves(&n["second"], out);
            }
        }
    }
    let mut placed = Vec::new();
    leaves(&l["layout"], &mut placed);
    placed.sort();
    let by_id = l["configById"].as_object().unwrap();
    let mut configured: Vec<String> = by_id.keys().cloned().collect();
    configured.sort();
    assert_eq!(placed, configured);
    let table = endobridge::session::channels::table();
    let schema_of = |topic: &str| {
        let c = table
            .iter()
            .find(|c| c.topic == topic)
            .unwrap_or_else(|| panic!("the layout reads {topic}, which no session holds"));
        c.schema.clone()
    };
    let mut read = Vec::new();
    for (id, cfg) in by_id {
        let kind = id.split('!').next().unwrap();
        match kind {
            "3D" => {
                assert_eq!(cfg["followTf"], endobridge::session::foxglove::TIP);
                for (t, v) in cfg["topics"].as_object().unwrap() {
                    assert_eq!(v["visible"], true);
                    read.push(t.clone());
                }
            }
            "Image" => read.push(cfg["imageMode"]["imageTopic"].as_str().unwrap().into()),
            "RawMessages" => read.push(cfg["topicPath"].as_str().unwrap().into()),
            "Plot" => {
                for path in cfg["paths"].as_array().unwrap() {
                    let (topic, field) = path["value"].as_str().unwrap().split_once('.').unwrap();
                    let s = schema_of(topic).expect("a plotted channel has a schema");
                    let s: serde_json::Value = serde_json::from_slice(&s.data).unwrap();
                    assert_eq!(
                        s["properties"][field]["type"], "number",
                        "{topic}.{field} is a number of its schema"
                    );
                    read.push(topic.into());
                }
            }
            other => panic!("a panel of kind {other}"),
        }
    }
    for t in &read {
        schema_of(t);
    }
    // what the issue asks the layout to show
    for t in [
        "/scene/wall",
        "/scope/tube",
        "/scope/world_from_tip",
        "/contact/force",
        "/scope/camera",
        "/scope/state",
        "/rig/link",
    ] {
        assert!(read.iter().any(|r| r == t), "the layout shows {t}");
    }
    let plotted: Vec<&str> = by_id["Plot!force"]["paths"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["value"].as_str().unwrap())
        .collect();
    assert!(
        plotted.contains(&"/scope/state.comfort_n"),
        "the comfort line"
    );
}

/// The copy keeps the recording's clock: a recording whose bytes start at 0.5 s (as a
/// daemon's do: the link's clock runs from its start) is exported with its samples at the
/// times of the bytes that carried them, and its Foxglove channels and counters on the same
/// clock, not shifted back to 0.
#[test]
fn an_export_keeps_the_recordings_clock() {
    let dir = tempfile::tempdir().unwrap();
    let shifted = dir.path().join("late.mcap");
    let chunks: Vec<(u64, Vec<u8>)> =
        endobridge_sim::recording::chunks(&fixture("wall_push.bin"), 1000)
            .unwrap()
            .into_iter()
            .map(|(t, b)| (t + 500_000, b))
            .collect();
    endobridge::session::write_rx(
        &shifted,
        &endobridge::session::SessionInfo::default(),
        &chunks,
    )
    .unwrap();
    let out = dir.path().join("out.mcap");
    let r = endobridge()
        .arg("replay")
        .arg(&shifted)
        .arg("--export")
        .arg(&out)
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let bytes = std::fs::read(&out).unwrap();
    let mut times: BTreeMap<String, Vec<u64>> = BTreeMap::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        times
            .entry(m.channel.topic.clone())
            .or_default()
            .push(m.log_time);
    }
    let rx: std::collections::BTreeSet<u64> = times["/rig/rx"].iter().copied().collect();
    assert_eq!(rx.first(), Some(&500_000_000));
    // each sample at the time of the bytes it came in
    assert!(times["/rig/sample"].iter().all(|t| rx.contains(t)));
    for topic in [
        "/scope/world_from_tip",
        "/scope/state",
        "/rig/link",
        "/rig/contact",
    ] {
        let t = &times[topic];
        assert!(
            t.iter()
                .all(|&t| (500_000_000..=*rx.last().unwrap()).contains(&t)),
            "{topic}: {:?} against the bytes' {:?}..{:?}",
            t.first(),
            rx.first(),
            rx.last()
        );
    }
}
