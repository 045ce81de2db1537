//! endobridge-sim: the rig emulator. It plays scripted scenarios (keyframes of insertion,
//! roll and the two knobs, interpolated) as protocol frames at a chosen rate, injects faults
//! on request, and measures the latency of the Contact answers from their echoed sequence
//! numbers. The binary (`endobridge-sim`) puts this on a pseudo-terminal, a serial device or
//! UDP; tests and the daemon's end-to-end tests use the library directly.
//!
//! Pure except [`pty`]: no async runtime, so it builds in seconds.

pub mod faults;
pub mod pty;
pub mod recording;
pub mod scenario;

pub use endobridge_stats::LatencyHistogram;
pub use faults::{FaultConfig, FaultCounters, FaultInjector};
pub use scenario::{Keyframe, Scenario};

/// The scenarios shipped with the simulator, by name.
pub const SCENARIOS: [(&str, &str); 7] = [
    ("intubation", include_str!("../scenarios/intubation.toml")),
    (
        "retroflexion",
        include_str!("../scenarios/retroflexion.toml"),
    ),
    ("wall-push", include_str!("../scenarios/wall_push.toml")),
    ("rough", include_str!("../scenarios/rough.toml")),
    ("tour", include_str!("../scenarios/tour.toml")),
    ("buttons", include_str!("../scenarios/buttons.toml")),
    ("exam", include_str!("../scenarios/exam.toml")),
];

/// The Hello the simulator sends (device 0x00514D00, firmware 1.0.0, up to 4 kHz).
pub fn hello() -> endobridge_protocol::Message {
    use endobridge_protocol::{Hello, Message, caps};
    Message::Hello(Hello {
        device_id: 0x0051_4D00,
        firmware_version: 0x0001_0000,
        capabilities: caps::SERIAL | caps::FORCE_FEEDBACK | caps::BUTTONS,
        max_rate_hz: 4000,
        hello_nonce: 0,
    })
}

/// A shipped scenario by name.
pub fn builtin(name: &str) -> Option<Scenario> {
    SCENARIOS
        .iter()
        .find(|(n, _)| *n == name)
        .map(|(n, text)| Scenario::parse(n, text).expect("shipped scenarios parse"))
}
