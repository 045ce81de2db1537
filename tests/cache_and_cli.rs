//! The scene cache (versioned, checksummed, refused when stale or corrupt) and the `bake`
//! command as a user runs it: clear errors, nothing written on bad input, atomic output.

use endobridge::config::Scene;
use endobridge::scene::cache::{self, CacheError};
use endobridge::scene::{self, Silent};
use std::path::Path;
use std::process::Command;

fn small() -> scene::BakedScene {
    let mut s = Scene::builtin();
    s.file.phantom.as_mut().unwrap().triangles = 3_000;
    s.file.textures.size = 16;
    scene::bake(&s, &Silent).unwrap()
}

#[test]
fn cache_round_trip_and_refusals() {
    let b = small();
    let bytes = cache::to_bytes(&b);
    let back = cache::from_bytes("c", &bytes, Some(b.meta.input_hash)).unwrap();
    assert_eq!(back.vertices, b.vertices);
    assert_eq!(back.triangles, b.triangles);
    assert_eq!(back.texture_data, b.texture_data);
    assert_eq!(back.meta.patches, b.meta.patches);
    assert_eq!(back.meta.centerline, b.meta.centerline);

    // stale: another scene's hash
    let e = cache::from_bytes("c", &bytes, Some(b.meta.input_hash ^ 1)).unwrap_err();
    assert!(
        matches!(e, CacheError::Stale { .. }) && e.to_string().contains("re-bake"),
        "{e}"
    );
    // one flipped bit in the payload
    let mut bad = bytes.clone();
    let k = bad.len() / 2;
    bad[k] ^= 0x10;
    let e = cache::from_bytes("c", &bad, None).unwrap_err();
    assert!(e.to_string().contains("checksum mismatch"), "{e}");
    // and in every byte of the header but the magic, the version (its own error) and the
    // CRC: the reserved words, the hash, the length (format 4; before, 12-23 and 36-39 loaded)
    for k in (12..32).chain(36..40) {
        let mut bad = bytes.clone();
        bad[k] ^= 0x01;
        let e = cache::from_bytes("c", &bad, None).unwrap_err();
        assert!(
            matches!(e, CacheError::Corrupt { .. }),
            "a flipped bit in header byte {k} loaded or gave {e}"
        );
    }
    // truncated
    let e = cache::from_bytes("c", &bytes[..bytes.len() - 5], None).unwrap_err();
    assert!(e.to_string().contains("truncated"), "{e}");
    // another format version
    let mut v = bytes.clone();
    v[8] = 99;
    let e = cache::from_bytes("c", &v, None).unwrap_err();
    assert!(matches!(e, CacheError::Version { found: 99, .. }), "{e}");
    // not a cache at all
    let e = cache::from_bytes("c", b"OFF\n3 1 0\n", None).unwrap_err();
    assert!(matches!(e, CacheError::NotACache { .. }));
}

fn endobridge() -> Command {
    Command::new(env!("CARGO_BIN_EXE_endobridge"))
}

/// Write `text` to `dir/name`, run `endobridge bake` on it (with `extra` arguments), expect
/// failure, return stderr.
fn bake_must_fail(dir: &Path, name: &str, text: &str, extra: &[&str]) -> String {
    let file = dir.join(name);
    std::fs::write(&file, text).unwrap();
    let r = endobridge()
        .args(["bake", file.to_str().unwrap()])
        .args(extra)
        .output()
        .unwrap();
    assert!(!r.status.success(), "{name} baked");
    String::from_utf8_lossy(&r.stderr).into_owned()
}

#[test]
fn bad_mesh_fails_with_file_and_line_and_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("bad.ebscene");
    std::fs::write(&out, b"previous cache").unwrap();
    let text = "OFF\n3 1 0\n0 0 0\n1 0 0\n0 nan 0\n3 0 1 2\n";
    let err = bake_must_fail(
        dir.path(),
        "bad.off",
        text,
        &["--out", out.to_str().unwrap()],
    );
    assert!(
        err.contains("bad.off:5:") && err.contains("finite"),
        "{err}"
    );
    // the old file is untouched and no temporary is left behind
    assert_eq!(std::fs::read(&out).unwrap(), b"previous cache");
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 2);
}

#[test]
fn absurd_header_fails_fast() {
    let dir = tempfile::tempdir().unwrap();
    let err = bake_must_fail(dir.path(), "huge.off", "OFF\n4000000000 1 0\n", &[]);
    assert!(
        err.contains("huge.off:2:") && err.contains("4000000000 vertices"),
        "{err}"
    );
}

#[test]
fn bake_writes_cache_and_stats_json() {
    let dir = tempfile::tempdir().unwrap();
    let mesh = dir.path().join("quad.obj");
    std::fs::write(&mesh, "v 0 0 0\nv 10 0 0\nv 10 10 0\nv 0 10 0\nf 1 2 3 4\n").unwrap();
    let out = dir.path().join("quad.ebscene");
    let stats = dir.path().join("quad.json");
    let r = endobridge()
        .args([
            "bake",
            mesh.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--stats",
            stats.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let json: serde_json::Value = serde_json::from_slice(&std::fs::read(&stats).unwrap()).unwrap();
    for key in [
        "vertices",
        "triangles",
        "patches",
        "single_patches_merged",
        "patches_along",
        "border_triangles",
        "duplicated_vertices",
        "boundary_edges",
        "nonmanifold_edges",
        "flipped_triangles",
        "max_uv_stretch",
        "mean_uv_stretch",
        "nonfinite_values",
        "centerline_points",
        "centerline_inside_fraction",
        "mucous_patches",
        "stage_ms",
    ] {
        assert!(json.get(key).is_some(), "stats lack {key}");
    }
    // the file's two triangles, their long edges split at bake (`[mesh] max_edge_mm`, 2 mm)
    let added = json["smoothed_triangles_added"]
        .as_u64()
        .expect("the split is counted");
    assert!(added > 0);
    assert_eq!(json["triangles"].as_u64(), Some(2 + added));
    assert_eq!(json["boundary_edges"], 4);
    assert_eq!(json["nonfinite_values"], 0);
    let baked = cache::load(&out, None).unwrap();
    assert_eq!(baked.triangles.len() as u64, 2 + added);
}

#[test]
fn scene_file_errors_name_the_line() {
    let dir = tempfile::tempdir().unwrap();
    let err = bake_must_fail(
        dir.path(),
        "s.toml",
        "seed = 1\n[lapped]\ntolerance = 3\n",
        &[],
    );
    assert!(
        err.contains("s.toml") && err.contains("line 3") && err.contains("tolerance"),
        "{err}"
    );
    // a missing mesh is named too
    let err = bake_must_fail(
        dir.path(),
        "s.toml",
        "[mesh]\npath = \"nowhere.off\"\n",
        &[],
    );
    assert!(err.contains("nowhere.off"), "{err}");
}

#[test]
fn rugae_values_out_of_range_are_refused_and_nothing_is_written() {
    let dir = tempfile::tempdir().unwrap();
    for (key, value, says) in [
        ("distension", "2.0", "distension = 2 must be in 0..1"),
        ("distension", "-0.5", "distension = -0.5 must be in 0..1"),
        (
            "height_mm",
            "-3.0",
            "height_mm = -3 must be a number of 0 or more",
        ),
        (
            "height_mm",
            "nan",
            "height_mm = NaN must be a number of 0 or more",
        ),
        (
            "height_mm",
            "inf",
            "height_mm = inf must be a number of 0 or more",
        ),
        (
            "spacing_mm",
            "0.0",
            "spacing_mm = 0 must be a positive number",
        ),
        (
            "spacing_mm",
            "-12.0",
            "spacing_mm = -12 must be a positive number",
        ),
    ] {
        let text = format!("[phantom]\ntriangles = 10000\n[rugae]\n{key} = {value}\n");
        let err = bake_must_fail(dir.path(), "r.toml", &text, &[]);
        assert!(err.contains(says), "{key} = {value}: {err}");
        assert!(
            !dir.path().join("r.ebscene").exists(),
            "{key} = {value}: a cache"
        );
    }
}

#[test]
fn pictures_are_png_written_whole_or_not_at_all() {
    let dir = tempfile::tempdir().unwrap();
    // a path that is not a PNG is refused before any work, and a file there is left alone
    for name in ["keep.jpg", "keep.bmp", "keep"] {
        let p = dir.path().join(name);
        std::fs::write(&p, b"precious").unwrap();
        for cmd in [&["render", "--out"][..], &["gallery", "--out"][..]] {
            let r = endobridge().args(cmd).arg(&p).output().unwrap();
            let err = String::from_utf8_lossy(&r.stderr);
            assert!(
                !r.status.success() && err.contains("give a path ending in .png"),
                "{err}"
            );
            assert_eq!(std::fs::read(&p).unwrap(), b"precious", "{cmd:?} {name}");
        }
    }
    // a failing render leaves an existing picture as it was
    let p = dir.path().join("keep.png");
    std::fs::write(&p, b"precious").unwrap();
    let r = endobridge()
        .args(["render", "--width", "0", "--out"])
        .arg(&p)
        .output()
        .unwrap();
    assert!(!r.status.success());
    assert_eq!(std::fs::read(&p).unwrap(), b"precious");
    // a render scale outside 0.1 to 1, or no number, is refused naming the flag
    for bad in ["0.09", "1.5", "nan", "0"] {
        let r = endobridge()
            .args(["render", "--render-scale", bad, "--out"])
            .arg(&p)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&r.stderr);
        assert!(
            !r.status.success()
                && err.contains("--render-scale")
                && err.contains("between 0.1 and 1"),
            "{bad}: {err}"
        );
        assert_eq!(std::fs::read(&p).unwrap(), b"precious");
    }
    // the gallery does not make directories it is not given
    let missing = dir.path().join("no/such/dir/g.png");
    let r = endobridge()
        .args(["gallery", "--out"])
        .arg(&missing)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(
        !r.status.success() && err.contains("no such directory"),
        "{err}"
    );
    assert!(!dir.path().join("no").exists());
}

#[test]
fn a_mesh_without_a_lumen_to_follow_is_warned_about() {
    let dir = tempfile::tempdir().unwrap();
    let tri = dir.path().join("tri.obj");
    std::fs::write(&tri, "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n").unwrap();
    let r = endobridge()
        .args(["bake", tri.to_str().unwrap(), "--out"])
        .arg(dir.path().join("tri.ebscene"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(err.contains("warning: no centre line"), "{err}");
}
