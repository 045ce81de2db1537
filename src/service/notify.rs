//! systemd's notify protocol (sd_notify(3)) through the `sd-notify` crate: READY=1 once the
//! scene is loaded and the link is up or waiting, WATCHDOG=1 while both loops make progress,
//! STATUS= lines for `systemctl status`, STOPPING=1 on the way out. Without NOTIFY_SOCKET
//! (not under systemd) every call does nothing. Tested against a fake NOTIFY_SOCKET
//! (tests/daemon.rs).

use sd_notify::NotifyState;
use std::time::Duration;

#[derive(Clone, Debug, Default)]
pub struct Notifier {
    enabled: bool,
    watchdog: Option<Duration>,
}

impl Notifier {
    pub fn from_env() -> Self {
        Self {
            enabled: std::env::var_os("NOTIFY_SOCKET").is_some(),
            watchdog: sd_notify::watchdog_enabled(),
        }
    }

    /// The WatchdogSec= systemd gave us, if any.
    pub fn watchdog_period(&self) -> Option<Duration> {
        self.watchdog
    }

    fn send(&self, states: &[NotifyState]) {
        if self.enabled
            && let Err(e) = sd_notify::notify(states)
        {
            tracing::warn!("sd_notify: {e}");
        }
    }

    pub fn status(&self, line: &str) {
        self.send(&[NotifyState::Status(line)]);
    }

    pub fn ready(&self, line: &str) {
        self.send(&[NotifyState::Ready, NotifyState::Status(line)]);
    }

    pub fn watchdog(&self) {
        if self.watchdog.is_some() {
            self.send(&[NotifyState::Watchdog]);
        }
    }

    /// A STATUS= line, and the stop's timeout pushed out by `for_s` (EXTEND_TIMEOUT_USEC):
    /// for work after STOPPING=1 whose length depends on the session (its report).
    pub fn extend(&self, line: &str, for_s: f64) {
        let usec = (for_s.max(0.0) * 1e6).min(u32::MAX as f64) as u32;
        self.send(&[
            NotifyState::Status(line),
            NotifyState::ExtendTimeoutUsec(usec),
        ]);
    }

    pub fn stopping(&self, recording: bool) {
        self.send(&[
            NotifyState::Stopping,
            NotifyState::Status(if recording {
                "stopping: zero force, finishing the recording"
            } else {
                "stopping: zero force"
            }),
        ]);
    }
}
