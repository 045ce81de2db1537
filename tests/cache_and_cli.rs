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
    assert_eq!(json["triangles"], 2);
    assert_eq!(json["boundary_edges"], 4);
    assert_eq!(json["nonfinite_values"], 0);
    let baked = cache::load(&out, None).unwrap();
    assert_eq!(baked.triangles.len(), 2);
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
