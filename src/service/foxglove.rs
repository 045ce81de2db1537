//! The scope for Foxglove (issue 24): a thread of its own that records the lumen wall once
//! (decimated here, not on the thread that starts the link), then takes the newest pose the
//! haptic path publishes at `[service] foxglove_hz` and records the tip, the tube and the
//! force in Foxglove's schemas and the state for the plots (`session::foxglove`). Off the rig thread and off the frame
//! thread: a slow renderer does not slow it, and it never makes the rig wait (the pose is
//! copied out of the watch at once; the recorder's queue drops rather than blocks).

use super::*;
use crate::session::foxglove as fox;

/// Start the thread, when the session is recorded and the rate is above 0.
pub(super) fn start_foxglove(
    cfg: &DaemonConfig,
    (scope, wall, limits): (Endoscope, Option<fox::WallSource>, fox::Limits),
    poses: Poses,
    recorder: Option<crate::session::RecorderHandle>,
    stop: Arc<AtomicBool>,
) -> Option<std::thread::JoinHandle<()>> {
    let hz = cfg.file.service.foxglove_hz;
    let rec = recorder.filter(|_| hz > 0.0)?;
    let triangles = cfg.file.service.foxglove_wall_triangles;
    std::thread::Builder::new()
        .name("endobridge-foxglove".into())
        .spawn(move || {
            if let Some(w) = wall.and_then(|w| w.decimated(0, triangles)) {
                rec.record(fox::event(0, fox::Topic::Wall, &w));
            }
            follow((scope, limits), poses, &rec, hz, &stop)
        })
        .map_err(|e| tracing::warn!("no thread for the Foxglove channels: {e}"))
        .ok()
}

fn follow(
    (scope, limits): (Endoscope, fox::Limits),
    mut poses: Poses,
    rec: &crate::session::RecorderHandle,
    hz: f64,
    stop: &AtomicBool,
) {
    let period = Duration::from_secs_f64(1.0 / hz);
    let mut next = Instant::now();
    while !stop.load(Relaxed) {
        if let Some((p, _)) = newest(&mut poses) {
            let t = p.host_us;
            let curve = scope.tube(&p.pose, 2.0);
            for e in fox::scope(t, &p, &curve, &limits) {
                rec.record(e);
            }
        }
        next += period;
        let now = Instant::now();
        if next > now {
            std::thread::sleep(next - now);
        } else {
            next = now;
        }
    }
}
