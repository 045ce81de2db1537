//! Link supervision, pure (no IO, time passed in): the Hello handshake with its version check
//! (and, protocol 1.1, a HelloRequest to a device that streams without one: a daemon that
//! restarted), staleness (no valid frame for `stale_after_us` means the daemon must command
//! zero force), counters for frames, CRC and other decode errors, sequence gaps and
//! duplicates (a repeated or older RigSample is counted and not answered, SPEC.md §3), Error
//! replies at most once per second, and logging once per burst instead of once per bad frame.
//! On a link with a key (SPEC.md §9) it counts the frames refused for authentication, answers
//! none of them, nor a version error (that frame was not authenticated), and asks a device
//! whose frames fail without a session for its Hello. The async runner in
//! [`super::transport`] feeds it; tests feed it directly.

use endobridge_protocol::{
    AuthError, DecodeError, ErrorMsg, Frame, Hello, HelloAck, Message, SeqStep, SigningKey,
    error_codes, sequence_step,
};

#[derive(Clone, Debug, PartialEq, Eq)]
pub struct LinkConfig {
    /// No valid frame for this long and the link is stale.
    pub stale_after_us: u64,
    /// Sample rate asked for in HelloAck.
    pub sample_rate_hz: u16,
    /// Host version sent in HelloAck (0x00MMmmpp).
    pub host_version: u32,
    /// A burst of errors ends after this much quiet; the next error starts a new burst.
    pub burst_quiet_us: u64,
    /// The authenticated mode's key (SPEC.md §9): every frame received is verified, every
    /// frame sent is signed. None: plain frames, and signed ones are refused.
    pub auth: Option<SigningKey>,
    /// Where the handshake is kept across the host's restarts (SPEC.md §8.5; the daemon's
    /// is `$RUNTIME_DIRECTORY/rig-link.json`); None: nothing kept, nothing resumed.
    pub handshake_file: Option<std::path::PathBuf>,
}

/// Error replies (SPEC.md §4.7) and HelloRequests go out at most this often.
pub const ERROR_REPLY_EVERY_US: u64 = 1_000_000;
pub const HELLO_REQUEST_EVERY_US: u64 = 100_000;

impl Default for LinkConfig {
    fn default() -> Self {
        Self {
            stale_after_us: 50_000,
            sample_rate_hz: 1000,
            host_version: host_version(),
            burst_quiet_us: 1_000_000,
            auth: None,
            handshake_file: None,
        }
    }
}

/// This build's version as HelloAck's `host_version`, 0x00MMmmpp (the software's, SPEC.md
/// §4.2; the protocol's version is in every header).
pub fn host_version() -> u32 {
    let part = |s: &str| s.parse::<u32>().unwrap_or(0) & 0xff;
    (part(env!("CARGO_PKG_VERSION_MAJOR")) << 16)
        | (part(env!("CARGO_PKG_VERSION_MINOR")) << 8)
        | part(env!("CARGO_PKG_VERSION_PATCH"))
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

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct LinkCounters {
    pub frames: u64,
    pub samples: u64,
    pub crc_errors: u64,
    /// Every frame refused at framing, CRC or header (SPEC.md §2 steps 1–6) or by the
    /// authenticated mode; an unknown id or a bad payload is a frame, counted on its own.
    pub decode_errors: u64,
    /// Times the decoder threw bytes away and picked up again at the next delimiter (every
    /// refused frame is one).
    pub resyncs: u64,
    pub version_errors: u64,
    pub unknown_messages: u64,
    /// Frames whose payload was out of range (an Error's text_len): counted, and answered
    /// with Error code 3 at most once a second.
    pub bad_payloads: u64,
    /// Frames missing by sequence number.
    pub sequence_gaps: u64,
    /// Frames whose sequence number repeated or went backwards (RigSamples among them are
    /// not answered).
    pub duplicates: u64,
    pub stale_events: u64,
    pub reconnects: u64,
    /// HelloRequests sent to a device streaming without a handshake.
    pub hello_requests: u64,
    /// Error frames sent (at most one a second).
    pub errors_sent: u64,
    /// Frames refused by the authenticated mode (SPEC.md §9): unsigned, forged, reflected,
    /// replayed, or signed on a link without a key. Never answered, never a force.
    pub auth_failures: u64,
    /// Among them, signed frames on a link without a key: the rig has a key, the host none.
    pub auth_unexpected: u64,
    /// Links resumed without a Hello from a handshake kept across a restart (SPEC.md §8.5).
    pub resumes: u64,
    /// Kept handshakes refused for good (another transport, a device that restarted, ...).
    pub resume_refused: u64,
    /// Bytes that waited in the transport when it was opened (sent while nobody listened):
    /// thrown away, never answered as if they were now.
    pub stale_input_bytes: u64,
}

/// At most once per `period_us`: true when the thing may happen now (and it is taken).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Every {
    last_us: Option<u64>,
}

impl LinkCounters {
    /// As the recording's `/rig/link` holds them (`session::channels`): one JSON object,
    /// a field each.
    pub fn to_json(&self) -> bytes::Bytes {
        serde_json::to_vec(self).expect("counters serialize").into()
    }
}

impl Every {
    pub fn ready(&mut self, now_us: u64, period_us: u64) -> bool {
        let ok = self
            .last_us
            .is_none_or(|t| now_us.saturating_sub(t) >= period_us || now_us < t);
        if ok {
            self.last_us = Some(now_us);
        }
        ok
    }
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
    /// A RigSample whose sequence number repeated or went back: do not answer it, do not
    /// use it (the pose must not go back).
    pub discard: bool,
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
    /// Refused frames log on their own bursts: a forged frame is not lost in CRC noise.
    auth_burst: Burst,
    error_reply: Every,
    hello_request: Every,
    /// The HelloAck this link's handshake was answered with (what the device runs by).
    ack: Option<HelloAck>,
    /// The newest RigSample in order: host µs, device µs, its header's protocol minor.
    last_sample: Option<(u64, u64, u8)>,
    /// A handshake an earlier run of the host kept (issue 20), offered for a device that
    /// streams without a Hello; taken once, dropped when the frames say another session.
    resume: Option<SavedLink>,
    resume_refusal: Option<&'static str>,
    /// CLOCK_BOOTTIME µs at this supervisor's host time 0 (the runner's clock), so that host
    /// times compare across processes; None: no handshake is kept or resumed.
    boot_base_us: Option<u64>,
    /// The transport the link is on now, as the runner describes it.
    transport: String,
    /// When the first HelloRequest of this wait for a Hello went out.
    first_request_us: Option<u64>,
}

/// What the host keeps of an answered handshake across its own restart (issue 20, SPEC.md
/// §8.5), in the service's runtime directory: a device that cannot answer a HelloRequest
/// (protocol 1.0) gets its link back without a Hello, but only when its frames prove it is
/// the same device session on the same transport (its clock went on, in step with the
/// host's, from the last sample kept).
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct SavedLink {
    /// The transport (`/dev/ttyUSB0 @ 921600`, `udp 127.0.0.1:9001`): another is another rig.
    pub transport: String,
    pub device_id: u32,
    pub firmware_version: u32,
    pub capabilities: u32,
    pub max_rate_hz: u16,
    /// The protocol minor in the device's headers (0: a 1.0 device, deaf to HelloRequest).
    pub minor: u8,
    /// What the HelloAck announced: the device runs by these, so a host configured
    /// otherwise since does not resume.
    pub sample_rate_hz: u16,
    pub stale_after_ms: u16,
    /// The newest RigSample kept: its device time, and its host time of receipt as
    /// CLOCK_BOOTTIME µs (a clock that goes on across processes, suspend included).
    pub device_us: u64,
    pub host_boot_us: u64,
}

/// A firmware version `0x00MMmmpp` as people write it: `M.m.p`.
fn firmware(v: u32) -> String {
    format!("{}.{}.{}", (v >> 16) & 0xff, (v >> 8) & 0xff, v & 0xff)
}

/// A kept handshake is not resumed after this long away (a daemon update takes seconds).
pub const RESUME_MAX_AWAY_US: u64 = 600_000_000;
/// A 1.1 device answers HelloRequest with its Hello; it is resumed only when this long has
/// passed since the first HelloRequest without one (a firmware that ignores them).
pub const RESUME_1_1_AFTER_US: u64 = 500_000;

/// How far the device's clock may have run from the host's while the host was away:
/// 100 ms (scheduling, transport buffers) plus 1 % of the time away (crystals are 0.01 %).
pub fn resume_tolerance_us(away_us: u64) -> u64 {
    100_000 + away_us / 100
}

/// Why a kept handshake cannot be resumed for this frame, or None when it can. `Err` means
/// never for this kept handshake (another session: drop it); `Ok(Some(_))` not for this frame
/// (a sample buffered while away, a 1.1 device still to answer).
pub fn resume_verdict(
    saved: &SavedLink,
    transport: &str,
    grant: (u16, u16),
    header: &endobridge_protocol::Header,
    host_boot_now_us: u64,
    asked_for_hello_us: Option<u64>,
) -> Result<Option<&'static str>, &'static str> {
    if saved.transport != transport {
        return Err("it was kept for another transport");
    }
    if grant != (saved.sample_rate_hz, saved.stale_after_ms) {
        return Err("the host's sample rate or stale_after_ms changed since the handshake");
    }
    if header.minor != saved.minor {
        return Err("the device speaks another protocol minor than the one kept");
    }
    if header.time_us < saved.device_us {
        return Err("the device's clock went back: it restarted");
    }
    let Some(away_us) = host_boot_now_us.checked_sub(saved.host_boot_us) else {
        return Err("it was kept after now (another boot)");
    };
    if away_us > RESUME_MAX_AWAY_US {
        return Err("it is older than 10 minutes");
    }
    let ran_us = header.time_us - saved.device_us;
    let tol = resume_tolerance_us(away_us);
    if ran_us > away_us + tol {
        return Err("the device's clock ran on further than the host's: not the same session");
    }
    if ran_us + tol < away_us {
        // behind: a sample buffered while the host was away; a fresh one may still agree
        return Ok(Some(
            "the device's clock is behind the host's (an old sample)",
        ));
    }
    if saved.minor >= 1 && asked_for_hello_us.is_none_or(|t| t < RESUME_1_1_AFTER_US) {
        return Ok(Some("a 1.1 device: waiting for its Hello"));
    }
    Ok(None)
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
            auth_burst: Burst::default(),
            error_reply: Every::default(),
            hello_request: Every::default(),
            ack: None,
            last_sample: None,
            resume: None,
            resume_refusal: None,
            boot_base_us: None,
            transport: String::new(),
            first_request_us: None,
        }
    }

    /// Host times compare across processes from now on: `boot_base_us` is CLOCK_BOOTTIME at
    /// this supervisor's host time 0.
    pub fn set_boot_base(&mut self, boot_base_us: u64) {
        self.boot_base_us = Some(boot_base_us);
    }

    /// The transport the link is (re)opened on, as the runner describes it.
    pub fn set_transport(&mut self, describe: &str) {
        describe.clone_into(&mut self.transport);
    }

    /// Offer a handshake an earlier run kept: resumed for the first RigSample without a
    /// Hello that proves the same device session (never on a keyed link: its session nonce
    /// is gone with the process that drew it).
    pub fn offer_resume(&mut self, saved: SavedLink) {
        if self.config.auth.is_none() {
            self.resume = Some(saved);
        }
    }

    /// Whether a kept handshake still waits to be resumed.
    pub fn resume_pending(&self) -> bool {
        self.resume.is_some()
    }

    /// What to keep of this link's handshake for a restart (None: no handshake, a keyed
    /// link, no sample yet, or no shared clock).
    pub fn saved(&self) -> Option<SavedLink> {
        let (h, a) = (self.device?, self.ack?);
        let (host_us, device_us, minor) = self.last_sample?;
        if self.config.auth.is_some() || self.state == LinkState::WaitingForHello {
            return None;
        }
        Some(SavedLink {
            transport: self.transport.clone(),
            device_id: h.device_id,
            firmware_version: h.firmware_version,
            capabilities: h.capabilities,
            max_rate_hz: h.max_rate_hz,
            minor,
            sample_rate_hz: a.sample_rate_hz,
            stale_after_ms: a.stale_after_ms,
            device_us,
            host_boot_us: self.boot_base_us? + host_us,
        })
    }

    /// The HelloAck this host answers `h` with.
    fn ack_for(&self, h: &Hello) -> HelloAck {
        HelloAck {
            host_version: self.config.host_version,
            accepted_capabilities: h.capabilities,
            sample_rate_hz: self.config.sample_rate_hz.min(h.max_rate_hz.max(1)),
            stale_after_ms: (self.config.stale_after_us / 1000).min(u16::MAX as u64) as u16,
            session_nonce: 0,
        }
    }

    /// A RigSample on a link without a handshake: resume the kept one if this frame proves
    /// the same device session. Returns the log line when it did (or when it will not).
    fn try_resume(&mut self, now_us: u64, f: &Frame) -> Option<String> {
        let saved = self.resume.as_ref()?;
        let boot_now = self.boot_base_us? + now_us;
        let hello = Hello {
            device_id: saved.device_id,
            firmware_version: saved.firmware_version,
            capabilities: saved.capabilities,
            max_rate_hz: saved.max_rate_hz,
            hello_nonce: 0,
        };
        let ack = self.ack_for(&hello);
        let asked = self.first_request_us.map(|t| now_us.saturating_sub(t));
        let verdict = resume_verdict(
            saved,
            &self.transport,
            (ack.sample_rate_hz, ack.stale_after_ms),
            &f.header,
            boot_now,
            asked,
        );
        match verdict {
            Err(why) => {
                let line = format!(
                    "rig {:#010x}: its handshake kept across the restart is not resumed: {why}; \
                     the rig must send its Hello (reconnect it)",
                    saved.device_id
                );
                self.resume = None;
                self.counters.resume_refused += 1;
                Some(line)
            }
            Ok(Some(why)) => {
                // said once per wait
                (self.resume_refusal.replace(why) != Some(why))
                    .then(|| format!("rig {:#010x}: not resumed yet: {why}", saved.device_id))
            }
            Ok(None) => {
                let away_ms = boot_now.saturating_sub(saved.host_boot_us) / 1000;
                let ran_ms = (f.header.time_us - saved.device_us) / 1000;
                let line = format!(
                    "rig {:#010x} firmware {} (protocol 1.{}) resumed without a Hello: the same \
                     device session (its clock ran {ran_ms} ms while the host was away {away_ms} \
                     ms); force ramps in from zero",
                    saved.device_id,
                    firmware(saved.firmware_version),
                    saved.minor,
                );
                self.resume = None;
                self.device = Some(hello);
                self.ack = Some(ack);
                self.state = LinkState::Up;
                self.counters.resumes += 1;
                Some(line)
            }
        }
    }

    /// Sequence number of the last valid frame since the handshake.
    pub fn last_seq(&self) -> Option<u16> {
        self.last_seq
    }

    /// The device went away: keep the counters, start over with the handshake.
    pub fn on_disconnect(&mut self) {
        self.state = LinkState::WaitingForHello;
        self.first_request_us = None;
        self.last_sample = None;
        self.last_seq = None;
        self.last_valid_us = None;
        self.counters.reconnects += 1;
    }

    /// SPEC.md §3.1 for a frame that passed framing, CRC and header (steps 1–6): `prev` moves
    /// only forward, repeated and older numbers are counted. True for a repeated or older one.
    /// Frames of an unknown id or with a bad payload pass here too: they were sent and
    /// received whole, so they are no gap (issue 20).
    fn step_sequence(&mut self, seq: u16) -> bool {
        match self.last_seq.map(|prev| sequence_step(prev, seq)) {
            Some(SeqStep::Duplicate | SeqStep::Older) => {
                self.counters.duplicates += 1;
                true
            }
            step => {
                if let Some(SeqStep::Gap { missing }) = step {
                    self.counters.sequence_gaps += missing as u64;
                }
                self.last_seq = Some(seq);
                false
            }
        }
    }

    pub fn on_frame(&mut self, now_us: u64, f: &Frame) -> Reaction {
        self.counters.frames += 1;
        self.last_valid_us = Some(now_us);
        if matches!(f.message, Message::Hello(_)) {
            // a Hello begins a new sequence (a device that restarted counts from 0 again)
            self.last_seq = None;
        }
        let older = self.step_sequence(f.header.seq);
        let mut reaction = Reaction {
            reply: None,
            log: None,
            discard: false,
        };
        match f.message {
            Message::Hello(h) => {
                self.device = Some(h);
                let ack = self.ack_for(&h);
                self.ack = Some(ack);
                // a Hello is a handshake of its own: nothing kept is resumed after it
                self.resume = None;
                self.first_request_us = None;
                self.last_sample = None;
                reaction.reply = Some(Message::HelloAck(ack));
                reaction.log = Some(format!(
                    "rig {:#010x} firmware {} (protocol {}.{}) connected",
                    h.device_id,
                    firmware(h.firmware_version),
                    f.header.major,
                    f.header.minor
                ));
                self.state = LinkState::Up;
            }
            Message::RigSample(_) if older => reaction.discard = true,
            Message::RigSample(_) | Message::Heartbeat(_) => {
                let sample = matches!(f.message, Message::RigSample(_));
                self.counters.samples += sample as u64;
                if sample {
                    self.last_sample = Some((now_us, f.header.time_us, f.header.minor));
                    if self.state == LinkState::WaitingForHello {
                        reaction.log = self.try_resume(now_us, f);
                    }
                }
                match self.state {
                    LinkState::Stale if sample => {
                        self.state = LinkState::Up;
                        reaction.log = Some("rig link recovered".into());
                    }
                    // a device streaming without a handshake (this daemon restarted while
                    // the rig kept its port open): ask it for its Hello (1.1)
                    LinkState::WaitingForHello
                        if self.hello_request.ready(now_us, HELLO_REQUEST_EVERY_US) =>
                    {
                        self.counters.hello_requests += 1;
                        self.first_request_us.get_or_insert(now_us);
                        reaction.reply = Some(Message::HelloRequest);
                        if self.counters.hello_requests == 1 && reaction.log.is_none() {
                            reaction.log = Some(
                                "rig streams without a handshake: asking for its Hello".into(),
                            );
                        }
                    }
                    _ => {}
                }
            }
            _ => {}
        }
        reaction
    }

    pub fn on_error(&mut self, now_us: u64, e: &DecodeError) -> Reaction {
        // an unknown id or a bad payload came whole through framing, CRC and header: a frame
        // of the link (SPEC.md §2 steps 7, 8), not a decode error, and nothing was resynced
        if matches!(
            e,
            DecodeError::UnknownMessage { .. } | DecodeError::BadPayload { .. }
        ) {
            self.counters.frames += 1;
        } else {
            self.counters.decode_errors += 1;
            self.counters.resyncs += 1;
        }
        if let DecodeError::Auth(a) = e {
            return self.on_auth_failure(now_us, a);
        }
        let keyed = self.config.auth.is_some();
        let error = match e {
            DecodeError::Crc { .. } => {
                self.counters.crc_errors += 1;
                None
            }
            DecodeError::UnknownMessage { id, seq } => {
                self.step_sequence(*seq);
                self.counters.unknown_messages += 1;
                Some((
                    error_codes::UNKNOWN_MESSAGE,
                    format!("unknown message id {id:#04x}: ignored"),
                ))
            }
            DecodeError::Version { .. } if keyed => {
                // SPEC.md §9.4: checked before the tag, so not authenticated: not answered
                self.counters.version_errors += 1;
                None
            }
            DecodeError::Version { major, minor } => {
                self.counters.version_errors += 1;
                Some((
                    error_codes::UNSUPPORTED_VERSION,
                    format!(
                        "protocol {major}.{minor} not supported: host speaks {}.x",
                        endobridge_protocol::PROTOCOL_MAJOR
                    ),
                ))
            }
            DecodeError::BadPayload { id, seq } => {
                self.step_sequence(*seq);
                self.counters.bad_payloads += 1;
                Some((
                    error_codes::BAD_PAYLOAD,
                    format!("malformed payload for message id {id:#04x}"),
                ))
            }
            _ => None,
        };
        // an Error answers a frame, not every frame: at most one a second (SPEC.md §4.7)
        let reply = error
            .filter(|_| self.error_reply.ready(now_us, ERROR_REPLY_EVERY_US))
            .map(|(code, text)| {
                self.counters.errors_sent += 1;
                Message::Error(ErrorMsg::new(code, &text))
            });
        let log = self
            .error_burst
            .hit(now_us, self.config.burst_quiet_us)
            .then(|| {
                format!("rig link: {e} (further errors in this burst are counted, not logged)")
            });
        Reaction {
            reply,
            log,
            discard: false,
        }
    }

    /// A frame refused by the authenticated mode: counted, logged once per burst, never
    /// answered but, on a keyed link without a working session (none yet: this host
    /// restarted; or stale: the device holds another one), by a HelloRequest at most every
    /// 100 ms, so that a device of the right key comes back with a Hello.
    fn on_auth_failure(&mut self, now_us: u64, a: &AuthError) -> Reaction {
        self.counters.auth_failures += 1;
        let unexpected = matches!(a, AuthError::Unexpected);
        self.counters.auth_unexpected += unexpected as u64;
        let log = self
            .auth_burst
            .hit(now_us, self.config.burst_quiet_us)
            .then(|| {
                if unexpected {
                    format!(
                        "rig link: {a}: the rig signs its frames and this host has no key; give it \
                     the rig's ([rig] udp_key_file, or --key-file) (further ones in this burst \
                     are counted, not logged)"
                    )
                } else {
                    format!(
                        "rig link: frame refused, {a} (SPEC.md §9: it moves no motor; further \
                     refusals in this burst are counted, not logged)"
                    )
                }
            });
        let reply = (self.config.auth.is_some()
            && self.state != LinkState::Up
            && self.hello_request.ready(now_us, HELLO_REQUEST_EVERY_US))
        .then(|| {
            self.counters.hello_requests += 1;
            Message::HelloRequest
        });
        Reaction {
            reply,
            log,
            discard: false,
        }
    }

    /// Would [`Self::tick`] at `now_us` declare the link stale?
    pub fn stale_due(&self, now_us: u64) -> bool {
        self.state == LinkState::Up
            && self
                .last_valid_us
                .is_some_and(|t| now_us.saturating_sub(t) > self.config.stale_after_us)
    }

    /// Advance time: a link with no valid frame for too long becomes stale.
    pub fn tick(&mut self, now_us: u64) -> Option<String> {
        if !self.stale_due(now_us) {
            return None;
        }
        self.state = LinkState::Stale;
        self.counters.stale_events += 1;
        let silent_ms = now_us.saturating_sub(self.last_valid_us.unwrap_or(now_us)) / 1000;
        Some(format!(
            "rig link stale: no valid frame for {silent_ms} ms; commanding zero force"
        ))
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

/// No backoff is shorter: whatever a configuration says, a runtime never spins.
pub const MIN_BACKOFF_MS: u64 = 10;

impl Backoff {
    pub fn new(initial_ms: u64, max_ms: u64) -> Self {
        let initial_ms = initial_ms.max(MIN_BACKOFF_MS);
        let max_ms = max_ms.max(initial_ms);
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
            hello_nonce: 0,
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
    fn a_device_streaming_without_a_handshake_is_asked_for_its_hello_at_most_every_100_ms() {
        let mut s = Supervisor::new(LinkConfig::default());
        let asked: Vec<bool> = (0..250u64)
            .map(|k| {
                let r = s.on_frame(k * 1000, &frame(k as u16, sample()));
                assert!(!r.discard);
                r.reply == Some(Message::HelloRequest)
            })
            .collect();
        let at: Vec<usize> = (0..asked.len()).filter(|&i| asked[i]).collect();
        assert_eq!(at, [0, 100, 200], "one HelloRequest per 100 ms");
        assert_eq!(s.counters.hello_requests, 3);
        assert!(!s.force_allowed(250_000), "no force without a handshake");
        // a heartbeat before the handshake is answered the same way, never brings it up
        let r = s.on_frame(400_000, &frame(300, Message::Heartbeat(Default::default())));
        assert_eq!(r.reply, Some(Message::HelloRequest));
        assert_eq!(s.state, LinkState::WaitingForHello);
        // the Hello: up, and no more requests
        let r = s.on_frame(401_000, &frame(0, hello()));
        let Some(Message::HelloAck(a)) = r.reply else {
            panic!("{r:?}")
        };
        assert_eq!(a.stale_after_ms, 50);
        assert_eq!(a.host_version, host_version());
        assert!(s.force_allowed(401_500));
        let r = s.on_frame(600_000, &frame(1, sample()));
        assert_eq!(r.reply, None);
    }

    #[test]
    fn repeated_and_older_samples_are_counted_and_not_answered_and_prev_never_moves_back() {
        let mut s = Supervisor::new(LinkConfig::default());
        s.on_frame(0, &frame(0, hello()));
        let mut discarded = vec![];
        // 0x8003 − 3 = 32768: forward; 4 − 0x8003 = 32769 (mod 65536): older
        for seq in [1u16, 2, 2, 1, 3, 0x8003, 4] {
            discarded.push(s.on_frame(10, &frame(seq, sample())).discard);
        }
        assert_eq!(discarded, [false, false, true, true, false, false, true]);
        assert_eq!(s.counters.duplicates, 3);
        assert_eq!(s.counters.sequence_gaps, 32767);
        assert_eq!(
            s.last_seq(),
            Some(0x8003),
            "an older frame does not move prev back"
        );
        assert_eq!(s.counters.samples, 4, "discarded samples are not samples");
        // a Hello starts a new sequence: seq 0 again is not a duplicate
        s.on_frame(20, &frame(0, hello()));
        assert!(!s.on_frame(21, &frame(1, sample())).discard);
    }

    /// SPEC.md §3: a frame discarded as damaged was sent with a sequence number, so it is a
    /// gap as well as its own error (gaps count numbers missing from the valid stream).
    #[test]
    fn a_damaged_frame_is_both_its_error_and_a_gap() {
        let mut s = Supervisor::new(LinkConfig::default());
        s.on_frame(0, &frame(0, hello()));
        s.on_frame(1000, &frame(1, sample()));
        s.on_error(
            2000,
            &DecodeError::Crc {
                expected: 1,
                found: 2,
            },
        ); // seq 2, damaged
        s.on_error(3000, &DecodeError::Version { major: 2, minor: 0 }); // seq 3, refused
        s.on_frame(4000, &frame(4, sample()));
        assert_eq!(s.counters.crc_errors, 1);
        assert_eq!(s.counters.version_errors, 1);
        assert_eq!(s.counters.sequence_gaps, 2);
        assert_eq!(s.counters.duplicates, 0);
    }

    #[test]
    fn error_replies_go_out_at_most_once_a_second_and_name_the_problem() {
        let mut s = Supervisor::new(LinkConfig::default());
        let v = DecodeError::Version { major: 2, minor: 0 };
        let replies: usize = (0..3000u64)
            .map(|k| s.on_error(k * 1000, &v).reply.is_some() as usize)
            .sum();
        assert_eq!(replies, 3, "3 s of wrong-major frames at 1 kHz: 3 Errors");
        assert_eq!(s.counters.version_errors, 3000);
        let r = s.on_error(
            10_000_000,
            &DecodeError::UnknownMessage { id: 0x55, seq: 9 },
        );
        let Some(Message::Error(e)) = r.reply else {
            panic!("{r:?}")
        };
        assert_eq!(e.code, error_codes::UNKNOWN_MESSAGE);
        assert!(e.text().contains("0x55"), "{}", e.text());
        let r = s.on_error(12_000_000, &DecodeError::BadPayload { id: 0x7f, seq: 0 });
        assert!(matches!(r.reply, Some(Message::Error(e)) if e.code == error_codes::BAD_PAYLOAD));
        let crc = DecodeError::Crc {
            expected: 1,
            found: 2,
        };
        assert_eq!(
            s.on_error(20_000_000, &crc).reply,
            None,
            "a CRC error is not answered"
        );
        assert_eq!(s.counters.errors_sent, 5);
    }

    #[test]
    fn stale_due_says_what_tick_would_do() {
        let mut s = Supervisor::new(LinkConfig::default());
        s.on_frame(0, &frame(0, hello()));
        assert!(!s.stale_due(50_000));
        assert!(s.stale_due(50_001));
        assert!(s.tick(50_001).is_some());
        assert!(!s.stale_due(90_000), "already stale");
        // a heartbeat keeps a link up but does not bring a stale one back
        s.on_frame(95_000, &frame(1, Message::Heartbeat(Default::default())));
        assert_eq!(s.state, LinkState::Stale);
        s.on_frame(96_000, &frame(2, sample()));
        assert_eq!(s.state, LinkState::Up);
    }

    #[test]
    fn no_backoff_is_shorter_than_10_ms_whatever_the_configuration() {
        let mut b = Backoff::new(0, 0);
        assert_eq!([b.next_delay_ms(), b.next_delay_ms()], [10, 10]);
        let mut b = Backoff::new(100, 0);
        assert_eq!([b.next_delay_ms(), b.next_delay_ms()], [100, 100]);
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
    fn keyed_links_count_refusals_answer_no_version_error_and_ask_a_sessionless_device_for_its_hello()
     {
        let mut s = Supervisor::new(LinkConfig {
            auth: Some(SigningKey::from_bytes([1; 32])),
            ..LinkConfig::default()
        });
        let unsigned = DecodeError::Auth(AuthError::Unsigned);
        let r = s.on_error(0, &unsigned);
        assert_eq!(
            r.reply,
            Some(Message::HelloRequest),
            "no session: ask for the Hello"
        );
        assert!(
            r.log.as_deref().is_some_and(|l| l.contains("unsigned")),
            "{r:?}"
        );
        let r = s.on_error(50_000, &DecodeError::Auth(AuthError::BadTag));
        assert_eq!(r.reply, None, "at most one HelloRequest per 100 ms");
        assert_eq!(r.log, None, "one log line per burst");
        assert_eq!(
            s.on_error(150_000, &unsigned).reply,
            Some(Message::HelloRequest)
        );
        // a session: refusals are counted and not answered at all
        s.on_frame(200_000, &frame(0, hello()));
        let replay = DecodeError::Auth(AuthError::Replay {
            time_us: 5,
            last_us: 9,
        });
        assert_eq!(s.on_error(210_000, &replay).reply, None);
        assert!(
            s.force_allowed(210_001),
            "a refused frame neither helps nor harms the link"
        );
        // the version check comes before the tag: not authenticated, so not answered
        let r = s.on_error(220_000, &DecodeError::Version { major: 2, minor: 0 });
        assert_eq!(r.reply, None);
        assert_eq!(s.counters.version_errors, 1);
        assert_eq!(s.counters.errors_sent, 0);
        // stale (the device holds another session): ask again
        assert!(!s.force_allowed(400_000));
        assert_eq!(
            s.on_error(400_000, &replay).reply,
            Some(Message::HelloRequest)
        );
        assert_eq!(s.counters.auth_failures, 5);
        assert_eq!(s.counters.hello_requests, 3);
        assert_eq!(s.counters.auth_unexpected, 0);
        assert_eq!(s.counters.decode_errors, 6);
    }

    #[test]
    fn a_link_without_a_key_counts_signed_frames_apart_and_says_what_to_configure() {
        let mut s = Supervisor::new(LinkConfig::default());
        let r = s.on_error(0, &DecodeError::Auth(AuthError::Unexpected));
        assert_eq!(
            r.reply, None,
            "a host without a key does not ask for anything"
        );
        assert!(
            r.log.as_deref().is_some_and(|l| l.contains("udp_key_file")),
            "{r:?}"
        );
        assert_eq!(
            (s.counters.auth_failures, s.counters.auth_unexpected),
            (1, 1)
        );
    }

    /// SPEC.md §2, §3.1: an unknown id (a newer device) and a bad payload passed framing,
    /// CRC and header; they are counted as what they are, and are no gap.
    #[test]
    fn unknown_ids_and_bad_payloads_in_a_lossless_stream_are_no_gaps() {
        let mut s = Supervisor::new(LinkConfig::default());
        s.on_frame(0, &frame(0, hello()));
        let mut seq = 0u16;
        for i in 0..45u64 {
            seq += 1;
            match i % 3 {
                0 => drop(s.on_frame(i * 1000, &frame(seq, sample()))),
                1 => drop(s.on_error(i * 1000, &DecodeError::UnknownMessage { id: 0x55, seq })),
                _ => drop(s.on_error(i * 1000, &DecodeError::BadPayload { id: 0x7f, seq })),
            }
        }
        let c = s.counters;
        assert_eq!((c.unknown_messages, c.bad_payloads), (15, 15));
        assert_eq!(
            (c.decode_errors, c.resyncs, c.frames),
            (0, 0, 46),
            "frames of the link, not errors"
        );
        assert_eq!(c.sequence_gaps, 0, "nothing was lost");
        assert_eq!(s.last_seq(), Some(45));
        // a repeated unknown frame is a duplicate, a real loss still a gap
        s.on_error(50_000, &DecodeError::UnknownMessage { id: 0x55, seq: 45 });
        s.on_frame(51_000, &frame(48, sample()));
        assert_eq!((s.counters.duplicates, s.counters.sequence_gaps), (1, 2));
    }

    fn kept(device_us: u64, host_boot_us: u64, minor: u8) -> SavedLink {
        SavedLink {
            transport: "/dev/ttyUSB0 @ 921600".into(),
            device_id: 7,
            firmware_version: 0x010203,
            capabilities: 0b1001,
            max_rate_hz: 500,
            minor,
            sample_rate_hz: 500,
            stale_after_ms: 50,
            device_us,
            host_boot_us,
        }
    }

    fn timed(seq: u16, minor: u8, time_us: u64) -> Frame {
        let mut f = frame(seq, sample());
        f.header.minor = minor;
        f.header.time_us = time_us;
        f
    }

    /// A supervisor of a restarted host: its host time 0 is boot time 100 s; the last run kept
    /// a sample of device time 40 s received at boot time 90 s (10 s before this run began).
    fn restarted(minor: u8) -> Supervisor {
        let mut s = Supervisor::new(LinkConfig::default());
        s.set_boot_base(100_000_000);
        s.set_transport("/dev/ttyUSB0 @ 921600");
        s.offer_resume(kept(40_000_000, 90_000_000, minor));
        s
    }

    #[test]
    fn a_10_device_of_the_same_session_is_resumed_at_its_first_sample_and_never_after_a_restart() {
        // the device's clock ran 10.02 s while the host was away 10.02 s: the same session
        let mut s = restarted(0);
        let r = s.on_frame(20_000, &timed(900, 0, 50_020_000));
        assert_eq!(s.state, LinkState::Up, "{r:?}");
        assert_eq!(
            r.reply, None,
            "a 1.0 device is not asked for a Hello it cannot send"
        );
        assert!(
            r.log
                .as_deref()
                .is_some_and(|l| l.contains("resumed without a Hello")),
            "{r:?}"
        );
        assert!(s.force_allowed(20_001));
        assert_eq!(s.counters.resumes, 1);
        assert_eq!(s.device.map(|h| h.device_id), Some(7));
        // it keeps its handshake anew (the kept file's next content)
        let again = s.saved().expect("kept again");
        assert_eq!(
            (again.device_us, again.host_boot_us),
            (50_020_000, 100_020_000)
        );
        assert_eq!(again.minor, 0);

        // the device restarted meanwhile: its clock went back. Never resumed, asked for a Hello
        let mut s = restarted(0);
        let r = s.on_frame(20_000, &timed(3, 0, 1_500_000));
        assert_eq!(s.state, LinkState::WaitingForHello);
        assert_eq!(r.reply, Some(Message::HelloRequest));
        assert!(
            r.log.as_deref().is_some_and(|l| l.contains("went back")),
            "{r:?}"
        );
        assert!(!s.resume_pending(), "dropped for good");
        // a later sample whose clock would agree does not bring it back either
        s.on_frame(200_000, &timed(4, 0, 50_200_000));
        assert_eq!(s.state, LinkState::WaitingForHello);
        assert_eq!((s.counters.resumes, s.counters.resume_refused), (0, 1));
    }

    #[test]
    fn a_kept_handshake_is_resumed_only_when_every_check_holds() {
        let at = |s: &mut Supervisor, t_us: u64, dev_us: u64| {
            s.on_frame(t_us, &timed((t_us / 1000) as u16, 0, dev_us));
            s.state
        };
        // a clock that ran on further than the host's (another session started elsewhere)
        let mut s = restarted(0);
        assert_eq!(at(&mut s, 20_000, 52_000_000), LinkState::WaitingForHello);
        assert!(!s.resume_pending());
        // another transport
        let mut s = restarted(0);
        s.set_transport("/dev/ttyUSB1 @ 921600");
        assert_eq!(at(&mut s, 20_000, 50_020_000), LinkState::WaitingForHello);
        assert!(!s.resume_pending());
        // another configuration than the HelloAck announced
        let mut s = Supervisor::new(LinkConfig {
            stale_after_us: 30_000,
            ..LinkConfig::default()
        });
        s.set_boot_base(100_000_000);
        s.set_transport("/dev/ttyUSB0 @ 921600");
        s.offer_resume(kept(40_000_000, 90_000_000, 0));
        assert_eq!(at(&mut s, 20_000, 50_020_000), LinkState::WaitingForHello);
        assert!(!s.resume_pending());
        // a keyed link never resumes (its session nonce died with the last run)
        let mut s = Supervisor::new(LinkConfig {
            auth: Some(SigningKey::from_bytes([1; 32])),
            ..LinkConfig::default()
        });
        s.set_boot_base(100_000_000);
        s.set_transport("/dev/ttyUSB0 @ 921600");
        s.offer_resume(kept(40_000_000, 90_000_000, 0));
        assert!(!s.resume_pending());
        // an old sample (buffered while away) waits; a fresh one of the same session resumes
        let mut s = restarted(0);
        assert_eq!(at(&mut s, 20_000, 41_000_000), LinkState::WaitingForHello);
        assert!(s.resume_pending());
        assert_eq!(at(&mut s, 21_000, 50_021_000), LinkState::Up);
        // at the edges of the tolerance: 100 ms + 1 % of 10.02 s = 200.2 ms
        assert_eq!(resume_tolerance_us(10_020_000), 200_200);
        let mut s = restarted(0);
        assert_eq!(at(&mut s, 20_000, 50_020_000 + 200_200), LinkState::Up);
        let mut s = restarted(0);
        assert_eq!(
            at(&mut s, 20_000, 50_020_000 + 200_201),
            LinkState::WaitingForHello
        );
        let mut s = restarted(0);
        assert_eq!(
            at(&mut s, 20_000, 50_020_000 - 200_201),
            LinkState::WaitingForHello
        );
        assert!(s.resume_pending(), "behind: maybe an old sample");
        // kept more than 10 minutes ago
        let mut s = Supervisor::new(LinkConfig::default());
        s.set_boot_base(1_000_000_000);
        s.set_transport("/dev/ttyUSB0 @ 921600");
        s.offer_resume(kept(40_000_000, 90_000_000, 0));
        assert_eq!(at(&mut s, 0, 950_000_000), LinkState::WaitingForHello);
        assert!(!s.resume_pending());
        // no shared clock (boot base unknown): nothing is resumed
        let mut s = Supervisor::new(LinkConfig::default());
        s.set_transport("/dev/ttyUSB0 @ 921600");
        s.offer_resume(kept(40_000_000, 90_000_000, 0));
        assert_eq!(at(&mut s, 20_000, 50_020_000), LinkState::WaitingForHello);
    }

    #[test]
    fn a_11_device_is_asked_for_its_hello_first_and_resumed_only_when_it_never_answers() {
        let mut s = restarted(1);
        let mut asked = 0;
        let mut up_at = None;
        for k in 0..700u64 {
            let t = 20_000 + k * 1000;
            let r = s.on_frame(t, &timed(k as u16, 1, 50_020_000 + k * 1000));
            asked += (r.reply == Some(Message::HelloRequest)) as u32;
            if s.state == LinkState::Up && up_at.is_none() {
                up_at = Some(k);
            }
        }
        assert_eq!(up_at, Some(500), "500 ms of HelloRequests unanswered");
        assert_eq!(asked, 5, "one every 100 ms until then");
        // the Hello arrives in time: a handshake, nothing resumed
        let mut s = restarted(1);
        s.on_frame(20_000, &timed(1, 1, 50_020_000));
        s.on_frame(30_000, &frame(0, hello()));
        assert!(!s.resume_pending());
        assert_eq!(s.counters.resumes, 0);
    }

    #[test]
    fn nothing_is_kept_before_a_handshake_or_on_a_keyed_link() {
        let mut s = Supervisor::new(LinkConfig::default());
        s.set_boot_base(1_000);
        s.set_transport("udp 127.0.0.1:9001");
        s.on_frame(0, &frame(0, sample()));
        assert_eq!(s.saved(), None, "no handshake");
        s.on_frame(10, &frame(1, hello()));
        assert_eq!(s.saved(), None, "no sample since the Hello");
        s.on_frame(20, &timed(2, 1, 777));
        let k = s.saved().unwrap();
        assert_eq!((k.device_us, k.host_boot_us, k.minor), (777, 1_020, 1));
        assert_eq!((k.sample_rate_hz, k.stale_after_ms), (500, 50));
        s.on_disconnect();
        assert_eq!(s.saved(), None, "the transport went away");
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
