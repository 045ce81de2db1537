//! Fault injection, each fault on its own knob: bit flips, dropped bytes, garbage bursts,
//! duplicated and reordered frames, frames of a wrong protocol version (stalls and
//! disconnects are timing, done by the player). Seeded, so a rough session is repeatable,
//! and counted, so a test can check that the daemon counted the same.

use endobridge_protocol::{CRC, MAX_FRAME};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// Probabilities are per frame.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FaultConfig {
    pub seed: u64,
    /// Flip one random bit of the frame.
    pub bit_flip: f64,
    /// Drop one random byte of the frame.
    pub drop_byte: f64,
    /// Send 1 to 32 random bytes (line noise) before the frame.
    pub garbage: f64,
    /// Send the frame twice.
    pub duplicate: f64,
    /// Swap the frame with the next one.
    pub reorder: f64,
    /// Send the frame as protocol major 2 (valid CRC).
    pub wrong_version: f64,
    /// Stop sending for `stall_ms` every `stall_every_s` seconds (0 = never).
    pub stall_every_s: f64,
    pub stall_ms: u64,
    /// Disconnect at these times (seconds into the scenario) and reconnect `reconnect_ms` later.
    pub disconnect_at_s: Vec<f64>,
    pub reconnect_ms: u64,
}

impl FaultConfig {
    pub fn validate(&self) -> Result<(), String> {
        for (name, p) in [
            ("bit_flip", self.bit_flip),
            ("drop_byte", self.drop_byte),
            ("garbage", self.garbage),
            ("duplicate", self.duplicate),
            ("reorder", self.reorder),
            ("wrong_version", self.wrong_version),
        ] {
            if !(0.0..=1.0).contains(&p) {
                return Err(format!(
                    "[faults] {name} = {p} must be a probability in 0..1"
                ));
            }
        }
        if !(self.stall_every_s >= 0.0) {
            return Err("[faults] stall_every_s must be >= 0".into());
        }
        Ok(())
    }

    pub fn any(&self) -> bool {
        self.bit_flip > 0.0
            || self.drop_byte > 0.0
            || self.garbage > 0.0
            || self.duplicate > 0.0
            || self.reorder > 0.0
            || self.wrong_version > 0.0
            || self.stall_every_s > 0.0
            || !self.disconnect_at_s.is_empty()
    }
}

/// What was injected.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FaultCounters {
    pub frames_in: u64,
    pub bit_flips: u64,
    pub dropped_bytes: u64,
    pub garbage_bursts: u64,
    pub duplicates: u64,
    pub reorders: u64,
    pub wrong_versions: u64,
    pub stalls: u64,
    pub disconnects: u64,
}

pub struct FaultInjector {
    pub config: FaultConfig,
    pub counters: FaultCounters,
    rng: ChaCha8Rng,
    held: Option<Vec<u8>>,
}

impl FaultInjector {
    pub fn new(config: FaultConfig) -> Self {
        let rng = ChaCha8Rng::seed_from_u64(config.seed ^ 0x6661_756c_7473);
        Self {
            config,
            counters: FaultCounters::default(),
            rng,
            held: None,
        }
    }

    /// Turn one wire frame into the bytes to send now (possibly none while a reordered
    /// frame is held back, possibly two frames).
    pub fn process(&mut self, frame: &[u8]) -> Vec<u8> {
        self.counters.frames_in += 1;
        let c = self.config.clone();
        let mut f = frame.to_vec();
        if self.rng.random_bool(c.wrong_version) {
            f = rewrite_major(&f, 2);
            self.counters.wrong_versions += 1;
        }
        self.flip_and_drop(&mut f);
        let mut out = Vec::with_capacity(f.len() * 2);
        self.noise(&mut out);
        let dup = self.rng.random_bool(c.duplicate);
        if dup {
            self.counters.duplicates += 1;
        }
        if let Some(h) = self.held.take() {
            out.extend(&f);
            out.extend(&h);
        } else if self.rng.random_bool(c.reorder) {
            self.counters.reorders += 1;
            self.held = Some(f.clone());
            return out;
        } else {
            out.extend(&f);
        }
        if dup {
            out.extend(&f);
        }
        out
    }

    /// Faults on bytes that are not one frame (a recorded chunk): bit flips, dropped bytes
    /// and garbage only; framing-level faults need whole frames.
    pub fn process_raw(&mut self, bytes: &[u8]) -> Vec<u8> {
        let mut f = bytes.to_vec();
        self.flip_and_drop(&mut f);
        let mut out = Vec::with_capacity(f.len() + 34);
        self.noise(&mut out);
        out.extend(f);
        out
    }

    /// Bit flip and dropped byte, each with its probability; the last byte (a frame's
    /// delimiter) is never touched.
    fn flip_and_drop(&mut self, f: &mut Vec<u8>) {
        if f.len() > 1 && self.rng.random_bool(self.config.bit_flip) {
            let bit = self.rng.random_range(0..(f.len() - 1) * 8);
            f[bit / 8] ^= 1 << (bit % 8);
            self.counters.bit_flips += 1;
        }
        if f.len() > 1 && self.rng.random_bool(self.config.drop_byte) {
            let at = self.rng.random_range(0..f.len() - 1);
            f.remove(at);
            self.counters.dropped_bytes += 1;
        }
    }

    /// With its probability, 1 to 32 random bytes of line noise ending at a delimiter (so the
    /// frame after it is intact).
    fn noise(&mut self, out: &mut Vec<u8>) {
        if self.rng.random_bool(self.config.garbage) {
            let n = self.rng.random_range(1..=32);
            out.extend((0..n).map(|_| self.rng.random::<u8>()));
            out.push(0);
            self.counters.garbage_bursts += 1;
        }
    }

    /// Whatever is still held back (call at the end).
    pub fn flush(&mut self) -> Vec<u8> {
        self.held.take().unwrap_or_default()
    }
}

/// Re-encode a wire frame with another major version and a valid CRC.
pub fn rewrite_major(frame: &[u8], major: u8) -> Vec<u8> {
    let end = frame.iter().position(|b| *b == 0).unwrap_or(frame.len());
    let mut body = [0u8; MAX_FRAME];
    let Ok(r) = cobs::decode(&frame[..end], &mut body) else {
        return frame.to_vec();
    };
    let n = r.frame_size();
    if n < 20 {
        return frame.to_vec();
    }
    body[0] = major;
    let crc = CRC.checksum(&body[..n - 4]);
    body[n - 4..n].copy_from_slice(&crc.to_le_bytes());
    let mut out = vec![0u8; MAX_FRAME + 2];
    let k = cobs::encode(&body[..n], &mut out);
    out[k] = 0;
    out.truncate(k + 1);
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use endobridge_protocol::*;

    fn frames(n: u16) -> Vec<Vec<u8>> {
        (0..n)
            .map(|i| {
                let mut out = [0u8; MAX_FRAME];
                let k = encode(
                    i,
                    0,
                    &Message::Heartbeat(Heartbeat {
                        uptime_ms: i as u32,
                    }),
                    &mut out,
                )
                .unwrap();
                out[..k].to_vec()
            })
            .collect()
    }

    fn decode(bytes: &[u8]) -> (Vec<Frame>, Vec<DecodeError>) {
        let mut d = Decoder::new();
        let (mut ok, mut bad) = (Vec::new(), Vec::new());
        d.push_slice(bytes, |r| match r {
            Ok(f) => ok.push(f),
            Err(e) => bad.push(e),
        });
        (ok, bad)
    }

    #[test]
    fn no_faults_is_transparent() {
        let mut inj = FaultInjector::new(FaultConfig::default());
        let all: Vec<u8> = frames(50).iter().flat_map(|f| inj.process(f)).collect();
        let (ok, bad) = decode(&all);
        assert_eq!((ok.len(), bad.len()), (50, 0));
    }

    #[test]
    fn each_fault_does_what_it_says() {
        let run = |cfg: FaultConfig| {
            let mut inj = FaultInjector::new(cfg);
            let mut all: Vec<u8> = frames(400).iter().flat_map(|f| inj.process(f)).collect();
            all.extend(inj.flush());
            (decode(&all), inj.counters)
        };
        let ((ok, bad), c) = run(FaultConfig {
            bit_flip: 0.2,
            seed: 1,
            ..Default::default()
        });
        assert!(c.bit_flips > 40);
        assert_eq!(
            ok.len() as u64 + c.bit_flips,
            400,
            "every flipped frame is refused, the rest pass"
        );
        assert!(bad.len() as u64 >= c.bit_flips);
        let ((ok, _), c) = run(FaultConfig {
            drop_byte: 0.2,
            seed: 2,
            ..Default::default()
        });
        assert_eq!(ok.len() as u64 + c.dropped_bytes, 400);
        let ((ok, bad), c) = run(FaultConfig {
            garbage: 0.3,
            seed: 3,
            ..Default::default()
        });
        assert_eq!(
            ok.len(),
            400,
            "noise before a delimiter never costs a frame"
        );
        // noise may hold zeros of its own, so one burst can make several bad frames
        assert!(
            c.garbage_bursts > 60 && !bad.is_empty() && bad.len() as u64 <= 33 * c.garbage_bursts
        );
        let ((ok, _), c) = run(FaultConfig {
            duplicate: 0.1,
            seed: 4,
            ..Default::default()
        });
        assert_eq!(ok.len() as u64, 400 + c.duplicates);
        let ((ok, _), c) = run(FaultConfig {
            reorder: 0.1,
            seed: 5,
            ..Default::default()
        });
        assert_eq!(ok.len(), 400);
        let backwards = ok
            .windows(2)
            .filter(|w| w[1].header.seq < w[0].header.seq)
            .count() as u64;
        // each swap steps back once, except a frame still held at the end (flushed last)
        assert!(
            c.reorders > 20 && c.reorders - backwards <= 1,
            "{backwards} vs {}",
            c.reorders
        );
        let ((ok, bad), c) = run(FaultConfig {
            wrong_version: 0.1,
            seed: 6,
            ..Default::default()
        });
        assert_eq!(ok.len() as u64 + c.wrong_versions, 400);
        assert!(
            bad.iter()
                .all(|e| matches!(e, DecodeError::Version { major: 2, .. }))
        );
    }

    #[test]
    fn probabilities_are_checked() {
        assert!(
            FaultConfig {
                bit_flip: 1.5,
                ..Default::default()
            }
            .validate()
            .unwrap_err()
            .contains("bit_flip")
        );
    }
}
