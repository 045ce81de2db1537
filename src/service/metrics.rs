//! The daemon's metrics: what `run` measured, its lines for the exit and every
//! `[service] metrics_every_s`, and the watchdog's rule of liveness (both loops moved).

use super::*;

/// What `run` measured, for the exit report and the tests.
#[derive(Clone, Debug, Default)]
pub struct RunReport {
    pub link: LinkReport,
    pub haptic: HapticStats,
    pub frames: u64,
    pub frame: FrameStats,
    pub stale_ms: u64,
    pub uptime_s: f64,
    pub recorded: Option<(std::path::PathBuf, u64)>,
    /// The session's report (its JSON), when one was written.
    pub report: Option<std::path::PathBuf>,
    /// The live assessment's last line (`[service] report`), for the exit's metrics.
    pub assessment: Option<String>,
}

/// One line per subject, for SIGUSR1, the periodic report and the exit.
pub fn metrics_lines(
    link: &LinkReport,
    h: &HapticStats,
    frames: u64,
    frame: &FrameStats,
    stale_ms: u64,
    uptime_s: f64,
) -> Vec<String> {
    let c = &link.counters;
    vec![
        format!(
            "metrics: uptime {uptime_s:.1} s; rig {} samples ({:.0}/s), {} frames, {} decode errors ({} CRC), {} version errors, {} auth failures, {} sequence gaps, {} stale events, {} reconnects, {stale_ms} ms not up",
            c.samples,
            c.samples as f64 / uptime_s.max(1e-9),
            c.frames,
            c.decode_errors,
            c.crc_errors,
            c.version_errors,
            c.auth_failures,
            c.sequence_gaps,
            c.stale_events,
            c.reconnects
        ),
        format!("metrics: host latency {}", link.host_latency.summary()),
        format!(
            "metrics: rig clock {}; time round trip {}; {} duplicates or older (not answered), {} HelloRequests, {} Errors sent, {} unknown messages, {} bad payloads, {} stale input bytes thrown away at open, {} links resumed without a Hello, {} kept handshakes refused",
            match link.clock_offset_us {
                Some(o) => format!("offset {o} µs (device − host)"),
                None => "offset unknown (no TimePong yet)".into(),
            },
            link.time_round_trip.summary().replace("answers", "pongs"),
            c.duplicates,
            c.hello_requests,
            c.errors_sent,
            c.unknown_messages,
            c.bad_payloads,
            c.stale_input_bytes,
            c.resumes,
            c.resume_refused
        ),
        format!(
            "metrics: contacts {} samples in contact ({} touches), deepest {:.2} mm, strongest {:.2} N, {} answers with force inhibited, {} rig faults",
            h.in_contact, h.touches, h.max_depth_mm, h.max_force_n, h.inhibited, h.rig_faults
        ),
        format!(
            "metrics: frames {} rendered ({:.1}/s) on {}, {} red-out, {frames} frame-loop turns; motion to photon {}",
            frame.rendered,
            frame.rendered as f64 / uptime_s.max(1e-9),
            frame.renderer,
            frame.redout_frames,
            frame
                .motion_to_photon
                .summary()
                .replace("answers", "frames")
        ),
        format!(
            "metrics: frame time {}; {}",
            frame.frame_time.summary().replace("answers", "frames"),
            match (frame.internal, frame.scale_range) {
                (Some((w, h)), Some((lo, hi))) => format!(
                    "dynamic resolution: now {w}×{h}, scale {lo:.3} to {hi:.3}, {} changes",
                    frame.scale_changes
                ),
                _ if frame.rendered == 0 => "dynamic resolution: no frame drawn".into(),
                _ => "dynamic resolution off".into(),
            }
        ),
        {
            // the frame thread's own CPU time per frame, by step, means in µs
            let (c, n) = (&frame.cpu_steps, frame.rendered.max(1) as f64);
            format!(
                "metrics: frame CPU per frame (mean µs) {:.0}: tube {:.0}, exposure {:.0}, uniforms {:.0}, culling {:.0}, encode {:.0}, submit {:.0}, red-out {:.0}, copy out {:.0}; waited for the rasteriser {:.0}",
                c.total() / n,
                c.tube / n,
                c.exposure / n,
                c.uniforms / n,
                c.culling / n,
                c.encode / n,
                c.submit / n,
                c.redout / n,
                c.copy_out / n,
                c.wait / n
            )
        },
    ]
}

/// The watchdog's rule: fed only when both the rig task and the frame loop moved since the
/// last look (a hung haptic path or a hung renderer must get the daemon restarted).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Liveness {
    last: Option<(u64, u64)>,
}

impl Liveness {
    /// `rig_ticks` and `frames` are counters that only grow while their loop runs.
    pub fn check(&mut self, rig_ticks: u64, frames: u64) -> bool {
        let alive = self.last.is_none_or(|(r, f)| rig_ticks > r && frames > f);
        self.last = Some((rig_ticks, frames));
        alive
    }
}
