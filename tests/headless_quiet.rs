//! Headless rendering says nothing about a display it does not use: without
//! XDG_RUNTIME_DIR (a systemd service, an ssh session) `endobridge render` used to print
//! libwayland's "error: XDG_RUNTIME_DIR is invalid or not set in the environment." twice,
//! from Mesa's Vulkan device-select layer looking for a Wayland display. Needs a Vulkan
//! adapter (lavapipe will do); says that it skipped where there is none, unless
//! ENDOBRIDGE_REQUIRE_GPU is set.

use std::process::Command;

#[test]
fn rendering_without_xdg_runtime_dir_prints_no_error() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("f.png");
    let o = Command::new(env!("CARGO_BIN_EXE_endobridge"))
        .args([
            "render", "--scene", "phantom", "--width", "64", "--height", "48", "--out",
        ])
        .arg(&out)
        .env("WGPU_BACKEND", "vulkan")
        .env_remove("XDG_RUNTIME_DIR")
        .env_remove("WAYLAND_DISPLAY")
        .env_remove("DISPLAY")
        .env_remove("RUST_BACKTRACE")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    if !o.status.success() {
        assert!(
            std::env::var_os("ENDOBRIDGE_REQUIRE_GPU").is_none(),
            "render failed where a GPU is required:\n{err}"
        );
        eprintln!(
            "skipped: no Vulkan adapter here ({})",
            err.lines().last().unwrap_or("")
        );
        return;
    }
    assert!(out.exists());
    assert!(!err.contains("XDG_RUNTIME_DIR"), "{err}");
    assert!(!err.to_lowercase().contains("error"), "{err}");
}
