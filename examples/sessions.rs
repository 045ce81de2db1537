//! Simulated sessions for the assessment's batch (issue 14 §3): `n` recordings of the
//! simulator's scenarios, each one varied (its keyframes' times, depths and knob angles
//! scaled by a seeded random factor), written through the daemon's own recorder as the
//! daemon would have recorded them, but not in real time.
//!
//!     cargo run --release --example sessions -- 100 /tmp/sessions
//!
//! Then `endobridge report` over them: benches/report_throughput.sh.

use rand::{RngExt, SeedableRng};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let n: usize = args.get(1).and_then(|a| a.parse().ok()).unwrap_or(100);
    let out = std::path::PathBuf::from(args.get(2).map_or("sessions", |s| s.as_str()));
    std::fs::create_dir_all(&out).expect("the output folder");
    let names = ["tour", "intubation", "retroflexion", "wall-push"];
    // the calibration recorded as the daemon records it (with the example rig's)
    let info = endobridge::session::SessionInfo {
        calibration_toml: toml::to_string(&endobridge::rig::calibration::Calibration::example())
            .expect("the calibration serialises"),
        scene_hash: String::new(),
    };
    let t = std::time::Instant::now();
    let mut seconds = 0.0;
    for k in 0..n {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(k as u64);
        let name = names[k % names.len()];
        let mut sc = endobridge_sim::builtin(name).expect("a shipped scenario");
        let time = rng.random_range(0.8..1.25);
        let depth = rng.random_range(0.92..1.06);
        let knobs = rng.random_range(0.7..1.1);
        for key in sc.keys.iter_mut() {
            key.t_s *= time;
            key.insertion_counts = (key.insertion_counts as f64 * depth) as i32;
            key.knob_ud_counts = (key.knob_ud_counts as f64 * knobs) as i32;
            key.knob_lr_counts = (key.knob_lr_counts as f64 * knobs) as i32;
            key.roll_counts += rng.random_range(-200..200);
        }
        seconds += sc.duration_s();
        let path = out.join(format!("session-{k:04}-{name}.mcap"));
        let r = endobridge::session::write_rx(&path, &info, &sc.chunks(usize::MAX))
            .expect("a recording");
        assert!(!r.failed() && r.dropped == 0, "{}: {r:?}", path.display());
    }
    println!(
        "{n} sessions ({seconds:.0} s of session time) in {} ({:.1} s)",
        out.display(),
        t.elapsed().as_secs_f64()
    );
}
