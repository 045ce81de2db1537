//! The live assessment (its own thread following the published poses) and the report of a
//! recorded session written when the daemon stops.

use super::*;

/// The live assessment: its thread, and its line for the metrics.
pub(super) struct Live {
    /// Gives the scene's parts back when it ends (the session's report needs them too).
    pub(super) thread: std::thread::JoinHandle<crate::assess::Anatomy>,
    pub(super) line: Arc<Mutex<String>>,
}

/// Follow the poses the haptic path publishes with an `assess::Assessor` (landmarks,
/// retroflexion, contact, path, forces) on a thread of its own, off the haptic path: it reads
/// the newest pose every 2 ms, so its times are good to a few milliseconds (the report at the
/// session's end takes every sample from the recording), until `stop`.
pub(super) fn start_live(
    (anatomy, line, params): (
        crate::assess::Anatomy,
        crate::scene::centerline::Centerline,
        crate::assess::Params,
    ),
    mut poses: Poses,
    stop: Arc<AtomicBool>,
) -> Live {
    let text = Arc::new(Mutex::new(String::new()));
    let out = text.clone();
    let thread = std::thread::Builder::new()
        .name("assessment".into())
        .spawn(move || {
            let mut a = crate::assess::Assessor::new(&anatomy, &line, params, 0.0);
            follow(&mut a, &mut poses, &stop, &out);
            drop(a);
            anatomy
        })
        .expect("a thread for the live assessment");
    Live { thread, line: text }
}

/// The live assessment's loop, until `stop`: every new pose into `a`, its line into `out`
/// five times a second.
pub(super) fn follow(
    a: &mut crate::assess::Assessor<'_>,
    poses: &mut Poses,
    stop: &AtomicBool,
    out: &Mutex<String>,
) {
    if let Ok(mut t) = out.lock() {
        *t = a.live_line();
    }
    let mut last_line = Instant::now();
    while !stop.load(Relaxed) {
        if let Some((p, _)) = newest(poses) {
            a.sample(&p);
        }
        if last_line.elapsed() >= Duration::from_millis(200) {
            last_line = Instant::now();
            if let Ok(mut t) = out.lock() {
                *t = a.live_line();
            }
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    if let Ok(mut t) = out.lock() {
        *t = a.live_line();
    }
}

/// The report of a recorded session (`endobridge report`), beside its recording; returns the
/// JSON's path.
pub(super) fn session_report(
    cfg: &DaemonConfig,
    baked: BakedScene,
    parts: Option<crate::assess::Anatomy>,
    how: String,
    recording: &std::path::Path,
) -> anyhow::Result<std::path::PathBuf> {
    use crate::assess::{page, run};
    let o = run::Options::default();
    let mut s = match parts {
        Some(p) => run::Assessing::with_parts(cfg.clone(), baked, p, how, o),
        None => run::Assessing::with_scene(cfg.clone(), baked, how, o),
    };
    let a = s.recording(recording, None)?;
    let dir = recording
        .parent()
        .map_or_else(|| std::path::PathBuf::from("."), |d| d.to_path_buf());
    let [json, ..] = page::write_report(&a, &s.anatomy, &a.seen, recording, &dir)?;
    Ok(json)
}
