//! Link supervision, pure (no IO, time passed in): the Hello handshake with its version check,
//! staleness (no valid frame for `stale_after_us` means the daemon must command zero force),
//! counters for frames, CRC and other decode errors, sequence gaps and duplicates, and
//! logging once per burst instead of once per bad frame. The async runner in
//! [`super::transport`] feeds it; tests feed it directly.

use endobridge_protocol::{
    DecodeError, ErrorMsg, Frame, Hello, HelloAck, Message, error_codes, sequence_gap,
};

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LinkConfig {
    /// No valid frame for this long and the link is stale.
    pub stale_after_us: u64,
    /// Sample rate asked for in HelloAck.
    pub sample_rate_hz: u16,
    /// Host version sent in HelloAck (0x00MMmmpp).
    pub host_version: u32,
    /// A burst of errors ends after this much quiet; the next error starts a new burst.
    pub burst_quiet_us: u64,
}

impl Default for LinkConfig {
    fn default() -> Self {
        Self {
            stale_after_us: 50_000,
            sample_rate_hz: 1000,
            host_version: 0x0000_0100,
            burst_quiet_us: 1_000_000,
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LinkState {
    /// Connected, no Hello yet.
    WaitingForHello,
    /// Hello accepted and frames arriving.
    Up,
    /// Hello accepted, but nothing valid for too long.
    Stale,
}

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct LinkCounters {
    pub frames: u64,
    pub samples: u64,
    pub crc_errors: u64,
    /// Every refused frame (CRC included).
    pub decode_errors: u64,
    /// Times the decoder threw bytes away and picked up again at the next delimiter (every
    /// refused frame is one).
    pub resyncs: u64,
    pub version_errors: u64,
    pub unknown_messages: u64,
    /// Frames missing by sequence number.
    pub sequence_gaps: u64,
    /// Frames whose sequence number repeated or went backwards.
    pub duplicates: u64,
    pub stale_events: u64,
    pub reconnects: u64,
}

/// Decides when a repeated problem is worth a log line: the first of a burst, and then only
/// after `quiet_us` without it; the rest are counted as suppressed.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Burst {
    last_us: Option<u64>,
    pub suppressed: u64,
}

impl Burst {
    /// True when this occurrence should be logged.
    pub fn hit(&mut self, now_us: u64, quiet_us: u64) -> bool {
        let fresh = self
            .last_us
            .is_none_or(|t| now_us.saturating_sub(t) >= quiet_us);
        self.last_us = Some(now_us);
        if !fresh {
            self.suppressed += 1;
        }
        fresh
    }
}

/// What the runner should do after a frame or an error.
#[derive(Clone, Debug, PartialEq)]
pub struct Reaction {
    /// A message to send back (HelloAck, Error).
    pub reply: Option<Message>,
    /// A line for the log (at most once per burst).
    pub log: Option<String>,
}

#[derive(Clone, Debug)]
pub struct Supervisor {
    pub config: LinkConfig,
    pub state: LinkState,
    pub counters: LinkCounters,
    pub device: Option<Hello>,
    last_valid_us: Option<u64>,
    last_seq: Option<u16>,
    error_burst: Burst,
}

impl Supervisor {
    pub fn new(config: LinkConfig) -> Self {
        Self {
            config,
            state: LinkState::WaitingForHello,
            counters: LinkCounters::default(),
            device: None,
            last_valid_us: None,
            last_seq: None,
            error_burst: Burst::default(),
        }
    }

    /// Sequence number of the last valid frame since the handshake.
    pub fn last_seq(&self) -> Option<u16> {
        self.last_seq
    }

    /// The device went away: keep the counters, start over with the handshake.
    pub fn on_disconnect(&mut self) {
        self.state = LinkState::WaitingForHello;
        self.last_seq = None;
        self.last_valid_us = None;
        self.counters.reconnects += 1;
    }

    pub fn on_frame(&mut self, now_us: u64, f: &Frame) -> Reaction {
        self.counters.frames += 1;
        self.last_valid_us = Some(now_us);
        if let Some(prev) = self.last_seq {
            let d = f.header.seq.wrapping_sub(prev);
            if d == 0 || d > 0x8000 {
                self.counters.duplicates += 1;
            } else {
                self.counters.sequence_gaps += sequence_gap(prev, f.header.seq) as u64;
            }
        }
        self.last_seq = Some(f.header.seq);
        let mut reply = None;
        let mut log = None;
        match f.message {
            Message::Hello(h) => {
                self.device = Some(h);
                reply = Some(Message::HelloAck(HelloAck {
                    host_version: self.config.host_version,
                    accepted_capabilities: h.capabilities,
                    sample_rate_hz: self.config.sample_rate_hz.min(h.max_rate_hz.max(1)),
                    stale_after_ms: (self.config.stale_after_us / 1000).min(u16::MAX as u64)
                        as u16,
                }));
                log = Some(format!(
                    "rig {:#010x} firmware {}.{}.{} (protocol {}.{}) connected",
                    h.device_id,
                    (h.firmware_version >> 16) & 0xff,
                    (h.firmware_version >> 8) & 0xff,
                    h.firmware_version & 0xff,
                    f.header.major,
                    f.header.minor
                ));
                self.state = LinkState::Up;
            }
            Message::RigSample(_) => {
                self.counters.samples += 1;
                if self.state == LinkState::Stale {
                    self.state = LinkState::Up;
                    log = Some("rig link recovered".into());
                }
            }
            _ => {}
        }
        Reaction { reply, log }
    }

    pub fn on_error(&mut self, now_us: u64, e: &DecodeError) -> Reaction {
        self.counters.decode_errors += 1;
        self.counters.resyncs += 1;
        let mut reply = None;
        match e {
            DecodeError::Crc { .. } => self.counters.crc_errors += 1,
            DecodeError::UnknownMessage { .. } => self.counters.unknown_messages += 1,
            DecodeError::Version { major, minor } => {
                self.counters.version_errors += 1;
                let text = format!(
                    "protocol {major}.{minor} not supported: host speaks {}.x",
                    endobridge_protocol::PROTOCOL_MAJOR
                );
                reply = Some(Message::Error(ErrorMsg::new(
                    error_codes::UNSUPPORTED_VERSION,
                    &text,
                )));
            }
            _ => {}
        }
        let log = self
            .error_burst
            .hit(now_us, self.config.burst_quiet_us)
            .then(|| {
                format!("rig link: {e} (further errors in this burst are counted, not logged)")
            });
        Reaction { reply, log }
    }

    /// Advance time: a link with no valid frame for too long becomes stale.
    pub fn tick(&mut self, now_us: u64) -> Option<String> {
        if self.state == LinkState::Up
            && let Some(t) = self.last_valid_us
            && now_us.saturating_sub(t) > self.config.stale_after_us
        {
            self.state = LinkState::Stale;
            self.counters.stale_events += 1;
            return Some(format!(
                "rig link stale: no valid frame for {} ms; commanding zero force",
                now_us.saturating_sub(t) / 1000
            ));
        }
        None
    }

    /// May the haptic path command a non-zero force now?
    pub fn force_allowed(&mut self, now_us: u64) -> bool {
        self.tick(now_us);
        self.state == LinkState::Up
    }
}

/// Capped exponential backoff for reconnecting.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Backoff {
    pub initial_ms: u64,
    pub max_ms: u64,
    next_ms: u64,
}

impl Backoff {
    pub fn new(initial_ms: u64, max_ms: u64) -> Self {
        Self {
            initial_ms,
            max_ms,
            next_ms: initial_ms,
        }
    }
    pub fn next_delay_ms(&mut self) -> u64 {
        let d = self.next_ms;
        self.next_ms = (self.next_ms.saturating_mul(2)).min(self.max_ms);
        d
    }
    pub fn reset(&mut self) {
        self.next_ms = self.initial_ms;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use endobridge_protocol::{Header, RigSample};

    fn frame(seq: u16, m: Message) -> Frame {
        Frame {
            header: Header {
                major: 1,
                minor: 0,
                id: m.id(),
                flags: 0,
                seq,
                len: 0,
                time_us: 0,
            },
            message: m,
        }
    }
    fn hello() -> Message {
        Message::Hello(Hello {
            device_id: 7,
            firmware_version: 0x010203,
            capabilities: 0b1001,
            max_rate_hz: 500,
        })
    }
    fn sample() -> Message {
        Message::RigSample(RigSample::default())
    }

    #[test]
    fn handshake_stale_and_recovery() {
        let mut s = Supervisor::new(LinkConfig::default());
        assert!(!s.force_allowed(0), "no force before the handshake");
        let r = s.on_frame(10, &frame(0, hello()));
        let Some(Message::HelloAck(a)) = r.reply else {
            panic!("{r:?}")
        };
        assert_eq!(
            a.sample_rate_hz, 500,
            "never ask for more than the device can send"
        );
        assert!(r.log.unwrap().contains("firmware 1.2.3"));
        s.on_frame(1_000, &frame(1, sample()));
        assert!(s.force_allowed(40_000));
        assert!(!s.force_allowed(52_000), "stale 51 ms after the last frame");
        assert_eq!(s.state, LinkState::Stale);
        assert_eq!(s.counters.stale_events, 1);
        assert!(!s.force_allowed(60_000));
        assert_eq!(s.counters.stale_events, 1, "one stale event per outage");
        let r = s.on_frame(61_000, &frame(2, sample()));
        assert_eq!(r.log.as_deref(), Some("rig link recovered"));
        assert!(s.force_allowed(61_001));
    }

    #[test]
    fn sequence_gaps_duplicates_and_wrap() {
        let mut s = Supervisor::new(LinkConfig::default());
        for seq in [65533, 65534, 65535, 0, 3, 3, 2] {
            s.on_frame(1, &frame(seq, sample()));
        }
        assert_eq!(s.counters.sequence_gaps, 2, "1 and 2 missing after 0");
        assert_eq!(s.counters.duplicates, 2, "3 repeated, 2 went backwards");
    }

    #[test]
    fn wrong_major_is_answered_and_errors_log_once_per_burst() {
        let mut s = Supervisor::new(LinkConfig::default());
        let r = s.on_error(0, &DecodeError::Version { major: 2, minor: 1 });
        let Some(Message::Error(e)) = r.reply else {
            panic!()
        };
        assert_eq!(e.code, error_codes::UNSUPPORTED_VERSION);
        assert_eq!(e.text(), "protocol 2.1 not supported: host speaks 1.x");
        assert!(r.log.is_some());
        let crc = DecodeError::Crc {
            expected: 1,
            found: 2,
        };
        let logged: usize = (1..100)
            .map(|i| s.on_error(i * 1000, &crc).log.is_some() as usize)
            .sum();
        assert_eq!(logged, 0, "one burst, already logged");
        assert!(
            s.on_error(5_000_000, &crc).log.is_some(),
            "a new burst after quiet"
        );
        assert_eq!(s.counters.crc_errors, 100);
        assert_eq!(s.counters.decode_errors, 101);
    }

    #[test]
    fn backoff_doubles_and_caps() {
        let mut b = Backoff::new(50, 400);
        let v: Vec<u64> = (0..6).map(|_| b.next_delay_ms()).collect();
        assert_eq!(v, [50, 100, 200, 400, 400, 400]);
        b.reset();
        assert_eq!(b.next_delay_ms(), 50);
    }

    #[test]
    fn disconnect_restarts_the_handshake() {
        let mut s = Supervisor::new(LinkConfig::default());
        s.on_frame(0, &frame(0, hello()));
        s.on_disconnect();
        assert_eq!(s.state, LinkState::WaitingForHello);
        assert_eq!(s.counters.reconnects, 1);
        assert!(!s.force_allowed(1));
    }
}
