//! The demo's tour: the daemon as the cabinet runs it (the real rig path over an internal
//! pseudo-terminal, the haptic path, the frame loop rendering headless) driven by the
//! simulator's `tour` scenario, with the answers' round trips measured on the rig's side
//! and a contact sheet of the frames at the end.

use super::config::DaemonConfig;
use super::{RunOptions, RunReport, ServiceError};
use crate::render::sheet::{SheetFrame, contact_sheet};
use endobridge_protocol::{Decoder, Message};
use endobridge_stats::LatencyHistogram;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

pub struct TourReport {
    pub run: RunReport,
    /// Rig side: sample written → its Contact read back, µs.
    pub round_trip: LatencyHistogram,
    pub samples: usize,
    pub answers: usize,
    pub sheet: PathBuf,
    pub sheet_frames: usize,
    pub scenario_s: f64,
}

/// Play `scenario` into a daemon serving `cfg` on a fresh pty; write the contact sheet to
/// `sheet_path`.
pub fn tour(
    cfg: &DaemonConfig,
    scenario: &endobridge_sim::Scenario,
    sheet_path: &Path,
) -> Result<TourReport, ServiceError> {
    let err = |e: std::io::Error| ServiceError::Other(format!("internal pty: {e}"));
    let (master, pty) = endobridge_sim::pty::open_pair().map_err(err)?;
    let (tx, rx) = std::sync::mpsc::channel();
    let duration = scenario.duration_s();
    let opts = RunOptions {
        seconds: Some(duration + 3.0),
        device: Some(pty),
        frames_out: Some(tx),
        sheet_every_ms: 500,
    };
    let cfg2 = cfg.clone();
    let daemon = std::thread::spawn(move || super::run(&cfg2, &opts));
    // a pty master reads EIO until the daemon has opened the other side
    endobridge_sim::pty::set_nonblocking(&master);
    let t = Instant::now();
    let mut probe = [0u8; 64];
    let mut m = master.try_clone().map_err(err)?;
    loop {
        match m.read(&mut probe) {
            Err(e) if e.raw_os_error() == Some(5) => {
                if t.elapsed() > Duration::from_secs(60) || daemon.is_finished() {
                    break;
                }
                std::thread::sleep(Duration::from_millis(10));
            }
            _ => break,
        }
    }
    let sent_at = std::sync::Arc::new(std::sync::Mutex::new(vec![None::<Instant>; 65536]));
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let acked = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let reader = {
        let (sent_at, stop, acked) = (sent_at.clone(), stop.clone(), acked.clone());
        let mut r = master.try_clone().map_err(err)?;
        std::thread::spawn(move || {
            let mut hist = LatencyHistogram::default();
            let mut answers = 0usize;
            let mut dec = Decoder::new();
            let mut buf = [0u8; 4096];
            while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                match r.read(&mut buf) {
                    Ok(n) if n > 0 => {
                        let now = Instant::now();
                        dec.push_slice(&buf[..n], |f| {
                            if let Ok(f) = &f
                                && let Message::HelloAck(_) = f.message
                            {
                                acked.store(true, std::sync::atomic::Ordering::Relaxed);
                            }
                            if let Ok(f) = f
                                && let Message::Contact(c) = f.message
                                && let Some(t) =
                                    sent_at.lock().unwrap()[c.answers_seq as usize].take()
                            {
                                answers += 1;
                                hist.record(now.duration_since(t).as_micros() as u64);
                            }
                        })
                    }
                    _ => std::thread::sleep(Duration::from_micros(100)),
                }
            }
            (hist, answers)
        })
    };
    let mut write = |bytes: &[u8]| {
        let mut b = bytes;
        let t = Instant::now();
        while !b.is_empty() && t.elapsed() < Duration::from_secs(2) {
            match m.write(b) {
                Ok(n) => b = &b[n..],
                Err(_) => std::thread::sleep(Duration::from_micros(100)),
            }
        }
    };
    // the scenario's clean stream: the Hello (sequence 0), then sample k with sequence k
    let chunks = scenario.chunks(usize::MAX);
    let Some((hello, samples)) = chunks.split_first() else {
        return Err(ServiceError::Other(
            "the tour scenario has no frames".into(),
        ));
    };
    // as a rig does (SPEC.md §4.1): the Hello again until a HelloAck, here every 200 ms for
    // at most 2 s (bytes that reach the pty while the daemon is still opening it are thrown
    // away by its open, SPEC.md §8.1)
    for _ in 0..10 {
        write(&hello.1);
        let sent = Instant::now();
        while !acked.load(std::sync::atomic::Ordering::Relaxed)
            && sent.elapsed() < Duration::from_millis(200)
        {
            std::thread::sleep(Duration::from_millis(1));
        }
        if acked.load(std::sync::atomic::Ordering::Relaxed) {
            break;
        }
    }
    // the first sample well inside the stale limit after the handshake
    std::thread::sleep(Duration::from_millis(5));
    let n = samples.len();
    let t0 = Instant::now();
    for (k, (t_us, bytes)) in samples.iter().enumerate() {
        if let Some(wait) = Duration::from_micros(*t_us).checked_sub(t0.elapsed()) {
            std::thread::sleep(wait);
        }
        sent_at.lock().unwrap()[(k + 1) % 65536] = Some(Instant::now());
        write(bytes);
    }
    std::thread::sleep(Duration::from_millis(200));
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    let (round_trip, answers) = reader
        .join()
        .map_err(|_| ServiceError::Other("the tour's reader panicked".into()))?;
    let run = daemon
        .join()
        .map_err(|_| ServiceError::Other("the daemon thread panicked".into()))??;
    let frames: Vec<SheetFrame> = rx.try_iter().collect();
    // (a window shows the frames: none come back for a sheet)
    if !cfg.file.service.window {
        contact_sheet(&frames, 6, 240)
            .save(sheet_path)
            .map_err(|e| ServiceError::Other(format!("{}: {e}", sheet_path.display())))?;
    }
    Ok(TourReport {
        run,
        round_trip,
        samples: n,
        answers,
        sheet: sheet_path.to_path_buf(),
        sheet_frames: frames.len(),
        scenario_s: duration,
    })
}
