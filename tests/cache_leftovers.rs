//! A cache write killed with `kill -9` leaves its temporary file beside the cache; the next
//! `endobridge bake` (or a load) removes it, and leaves other programs' files alone.

use std::process::Command;
use std::time::{Duration, SystemTime};

#[test]
fn the_next_bake_removes_what_a_killed_cache_write_left_and_nothing_else() {
    let dir = tempfile::tempdir().unwrap();
    let cache = dir.path().join("c.ebscene");
    // what a writer killed mid-write leaves: our name with its (now dead) pid ...
    let mut child = Command::new("true").spawn().unwrap();
    let dead = child.id();
    child.wait().unwrap();
    let ours = dir.path().join(format!(".c.ebscene.tmp-{dead}-Xy12Zq"));
    std::fs::write(&ours, b"EBSCENE\0 half a cache").unwrap();
    // ... and, from a build before this naming, tempfile's default name, a minute old
    let legacy = dir.path().join(".tmpA1b2C3");
    std::fs::write(&legacy, b"EBSCENE\0 half a cache").unwrap();
    let old = SystemTime::now() - Duration::from_secs(600);
    std::fs::File::options()
        .write(true)
        .open(&legacy)
        .unwrap()
        .set_modified(old)
        .unwrap();
    // another program's temporary of the same form, and a fresh one of ours being written
    let theirs = dir.path().join(".tmpQ9w8E7");
    std::fs::write(&theirs, b"someone else's").unwrap();
    std::fs::File::options()
        .write(true)
        .open(&theirs)
        .unwrap()
        .set_modified(old)
        .unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_endobridge"))
        .args(["bake", "phantom", "--triangles", "10000", "--out"])
        .arg(&cache)
        .env_remove("RUST_BACKTRACE")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(cache.exists());
    assert!(!ours.exists(), "{err}");
    assert!(!legacy.exists(), "{err}");
    assert!(theirs.exists(), "another program's file was removed");
    assert!(
        err.contains(&format!("removed {}", ours.display())),
        "the removal is logged: {err}"
    );
    let left: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    let mut left = left;
    left.sort();
    assert_eq!(
        left,
        vec![".tmpQ9w8E7", "c.ebscene"],
        "nothing else beside the cache"
    );
}
