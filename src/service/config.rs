//! The daemon's configuration file (`/etc/endobridge/endobridge.toml`, example in
//! `systemd/endobridge.toml`): which scene, which rig transport, the scope's profile, the
//! force law, the input filter, and where sessions are recorded. Unknown keys are errors;
//! relative paths are relative to the file. A UDP rig's signing key (`[rig] udp_key_file`,
//! SPEC.md §9) is read and checked here, at load, and kept out of everything serialised.

use crate::contact::{ForceParams, Method};
use crate::scene::file::{read_file, read_toml};
use crate::scope::ScopeProfile;
use crate::scope::filter::OneEuroParams;
use endobridge_protocol::SigningKey;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneSection {
    /// `phantom`, a scene file (.toml), or a mesh (.off, .obj, .stl, .esff).
    pub source: String,
    /// The baked cache: loaded when it matches the source, baked and written when not.
    pub cache: Option<String>,
    /// Phantom size (only for `phantom`).
    pub triangles: Option<usize>,
}

impl Default for SceneSection {
    fn default() -> Self {
        Self {
            source: "phantom".into(),
            cache: None,
            triangles: None,
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TransportKind {
    Serial,
    Udp,
    Can,
    Hid,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RigSection {
    pub transport: TransportKind,
    /// Serial device (`/dev/endobridge-rig` with the shipped udev rule).
    pub device: String,
    pub baud: u32,
    /// UDP: local address to bind (loopback unless an interface's address is named: a rig on
    /// a network should use the authenticated mode) and the rig's address.
    pub udp_bind: String,
    pub udp_peer: String,
    /// UDP: the authenticated mode's key (SPEC.md §9), a file of 64 hex digits readable by
    /// the daemon alone. Every frame is then signed and checked: forged, replayed or
    /// reflected frames are refused and move no motor.
    pub udp_key_file: Option<String>,
    /// The key read from `udp_key_file` when the configuration was loaded (never written
    /// out: not in `check-config` output, not in recordings).
    #[serde(skip)]
    pub udp_key: Option<SigningKey>,
    /// CAN interface.
    pub can: String,
    /// USB HID vendor and product id of the rig (the udev rule's).
    pub hid_vendor: u16,
    pub hid_product: u16,
    /// Calibration file; the example gastroscope rig when absent.
    pub calibration: Option<String>,
    /// No valid frame for this long and force goes to zero.
    pub stale_after_ms: u64,
    pub sample_rate_hz: u16,
    /// Reconnect backoff (10 ms to 60 s; a serial rig's device node that reappears is
    /// opened at once, whatever the backoff).
    pub reconnect_initial_ms: u64,
    pub reconnect_max_ms: u64,
    /// SCHED_FIFO priority of the rig thread (1-99; 0: normal scheduling). Refused without
    /// the right (`LimitRTPRIO=` in the unit, `ulimit -r`): logged once, and it runs at
    /// normal priority.
    pub realtime_priority: u8,
    /// The rig thread on a CPU of its own (the last the daemon may use), every other thread
    /// (the renderer's on the CPU included) on the others; with one CPU, nothing is pinned.
    pub own_cpu: bool,
}

impl Default for RigSection {
    fn default() -> Self {
        Self {
            transport: TransportKind::Serial,
            device: "/dev/endobridge-rig".into(),
            baud: 921_600,
            udp_bind: "127.0.0.1:9000".into(),
            udp_peer: "127.0.0.1:9001".into(),
            udp_key_file: None,
            udp_key: None,
            can: "can0".into(),
            hid_vendor: 0x1209,
            hid_product: 0x0001,
            calibration: None,
            stale_after_ms: 50,
            sample_rate_hz: 1000,
            reconnect_initial_ms: 50,
            reconnect_max_ms: 2000,
            realtime_priority: 50,
            own_cpu: true,
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ContactSection {
    pub method: Method,
    /// Search reach beyond the scope's radius.
    pub margin_mm: f64,
}

impl Default for ContactSection {
    fn default() -> Self {
        Self {
            method: Method::MaxDistance,
            margin_mm: 1.0,
        }
    }
}

/// `[service] render`: `"auto"`, `true` or `false`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum RenderMode {
    /// Only where the frames are seen: a window, or the demo's contact sheet.
    #[default]
    Auto,
    /// Every frame, headless too.
    Always,
    /// Never: the haptic path alone.
    Never,
}

impl RenderMode {
    /// Render, given whether a window or a taker of frames is there?
    pub fn renders(self, seen: bool) -> bool {
        match self {
            Self::Auto => seen,
            Self::Always => true,
            Self::Never => false,
        }
    }
}

impl Serialize for RenderMode {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            Self::Auto => s.serialize_str("auto"),
            Self::Always => s.serialize_bool(true),
            Self::Never => s.serialize_bool(false),
        }
    }
}

impl<'de> Deserialize<'de> for RenderMode {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl serde::de::Visitor<'_> for V {
            type Value = RenderMode;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("\"auto\", true or false")
            }
            fn visit_bool<E: serde::de::Error>(self, v: bool) -> Result<RenderMode, E> {
                Ok(if v {
                    RenderMode::Always
                } else {
                    RenderMode::Never
                })
            }
            fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<RenderMode, E> {
                match v {
                    "auto" => Ok(RenderMode::Auto),
                    _ => Err(E::invalid_value(serde::de::Unexpected::Str(v), &self)),
                }
            }
        }
        d.deserialize_any(V)
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ServiceSection {
    /// Rate of the frame loop (headless renders; a window presents at the display's rate).
    pub frame_hz: f64,
    /// Record every run as an MCAP session here (one file per start).
    pub record_dir: Option<String>,
    /// Write each recorded session's report (PNG, HTML, JSON: `endobridge report`) beside its
    /// recording when the session ends.
    pub report: bool,
    /// Also print the metrics this often (0: only on SIGUSR1 and at exit).
    pub metrics_every_s: f64,
    /// When to render (wgpu): `"auto"` (the default) only where the frames are seen, in the
    /// window (`window = true`), taken by the demo's contact sheet, or as the Foxglove camera
    /// (`foxglove_camera_hz` above 0, recorded or live); `true` every frame,
    /// headless too (frames nobody sees still cost the haptic path its CPU); `false` never.
    /// Without an adapter the daemon says so and serves the haptic path alone.
    pub render: RenderMode,
    pub render_width: u32,
    pub render_height: u32,
    /// How red-out is decided: `cpu` (the haptic path's contact), `whole-buffer` (§4.6) or
    /// `centre2x2` (§5.2).
    pub redout: crate::render::RedoutSource,
    /// §5.1's vertex layout: `one-pass` or `two-pass` (docs/PERFORMANCE.md measures both).
    pub vertex_layout: crate::render::VertexLayout,
    /// Present the frames on a monitor (a build with `--features window`); the frame loop
    /// then runs at the display's rate, not `frame_hz`, and renders at the window's size.
    pub window: bool,
    /// The monitor, by name (e.g. "HDMI-1") or index; absent: the first.
    pub window_monitor: Option<String>,
    /// Borderless fullscreen on that monitor (else a window of the render size).
    pub window_fullscreen: bool,
    /// Render at this fraction of the window's size (0.1 to 1), scaled up onto it.
    pub window_render_scale: f32,
    /// Level of detail: wall chunks farther than this are drawn simplified (absent: off).
    pub lod_beyond_mm: Option<f32>,
    /// Dynamic resolution (headless frames): the tissue is drawn at the largest fraction of
    /// `render_width`×`render_height` that holds `frame_hz` on this machine, scaled up to it
    /// (`render::pacing`); false: always the full size.
    pub dynamic_resolution: bool,
    /// The smallest fraction of the render size dynamic resolution goes down to (0.1 to 1).
    pub min_render_scale: f64,
    /// Foxglove (issue 24): the scope's tip, tube and force recorded in Foxglove's schemas
    /// this often (Hz; 0: not recorded), beside the lumen wall once at the start.
    pub foxglove_hz: f64,
    /// The scope camera recorded as JPEG for Foxglove this often (Hz; 0, the default: off;
    /// only frames the daemon renders).
    pub foxglove_camera_hz: f64,
    /// The lumen wall for Foxglove's 3D panel, decimated to at most this many triangles (0:
    /// no wall; at most 1,000,000).
    pub foxglove_wall_triangles: usize,
}

impl Default for ServiceSection {
    fn default() -> Self {
        Self {
            frame_hz: 60.0,
            record_dir: None,
            report: true,
            metrics_every_s: 0.0,
            render: RenderMode::Auto,
            render_width: 640,
            render_height: 512,
            redout: crate::render::RedoutSource::Cpu,
            vertex_layout: crate::render::VertexLayout::TwoPass,
            window: false,
            window_monitor: None,
            window_fullscreen: true,
            window_render_scale: 1.0,
            lod_beyond_mm: None,
            dynamic_resolution: true,
            min_render_scale: 0.25,
            foxglove_hz: 30.0,
            foxglove_camera_hz: 0.0,
            foxglove_wall_triangles: 20_000,
        }
    }
}

/// `[foxglove]`: the session live in Foxglove (issue 24 §2), off unless `listen` is given.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FoxgloveSection {
    /// Serve the session's channels live over Foxglove's WebSocket protocol here: a port
    /// alone (`"8765"`) listens on the loopback only; an address and port (`"0.0.0.0:8765"`
    /// for every interface, `"192.168.1.20:8765"` for one) where it says (a bare number, `listen
    /// = 8765`, is a port too). Absent: off.
    #[serde(deserialize_with = "string_or_port", default)]
    pub listen: Option<String>,
    /// Each client's queue, in messages: a client that falls this far behind loses its
    /// oldest messages (the rig never waits for it).
    pub backlog: usize,
}

impl Default for FoxgloveSection {
    fn default() -> Self {
        Self {
            listen: None,
            backlog: 1024,
        }
    }
}

/// The most `[foxglove] backlog` may be: each client may hold this many messages, and a
/// camera frame is tens of kB (10,000 of them: a few hundred MB for a client that stopped).
pub const MAX_BACKLOG: usize = 10_000;

/// `listen` as a string, or a bare port number.
fn string_or_port<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Option<String>, D::Error> {
    #[derive(Deserialize)]
    #[serde(untagged)]
    enum Listen {
        Text(String),
        Port(i64),
    }
    Ok(Option::<Listen>::deserialize(d)?.map(|l| match l {
        Listen::Text(s) => s,
        Listen::Port(p) => p.to_string(),
    }))
}

/// `[foxglove] listen`'s address: a port alone is the loopback's.
pub fn listen_addr(listen: &str) -> Result<std::net::SocketAddr, String> {
    use std::net::{Ipv4Addr, SocketAddr, ToSocketAddrs};
    let l = listen.trim();
    let bad = |why: String| {
        format!(
            "[foxglove] listen = {listen:?}: {why} (a port alone, \"8765\", listens on the \
             loopback; \"0.0.0.0:8765\" on every interface)"
        )
    };
    let digits = |t: &str| !t.is_empty() && t.bytes().all(|b| b.is_ascii_digit());
    let port = l.strip_prefix(':').unwrap_or(l);
    if digits(port) {
        return match port.parse::<u16>() {
            Ok(p) => Ok(SocketAddr::from((Ipv4Addr::LOCALHOST, p))),
            Err(_) => Err(bad(format!("port {port} is past 65535"))),
        };
    }
    if let Ok(a) = l.parse::<SocketAddr>() {
        return Ok(a);
    }
    match l.rsplit_once(':') {
        None if !l.is_empty() => {
            return Err(bad(format!(
                "no port: give an address and a port (an interface's name such as {l:?} is \
                 not taken: give its address)"
            )));
        }
        Some((_, p)) if digits(p) && p.parse::<u16>().is_err() => {
            return Err(bad(format!("port {p} is past 65535")));
        }
        _ => {}
    }
    match l.to_socket_addrs() {
        Ok(mut a) => a.next().ok_or_else(|| bad("names no address".into())),
        Err(e) => Err(bad(e.to_string())),
    }
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DaemonFile {
    pub scene: SceneSection,
    pub rig: RigSection,
    pub scope: ScopeProfile,
    pub force: ForceParams,
    pub filter: OneEuroParams,
    pub contact: ContactSection,
    pub service: ServiceSection,
    pub foxglove: FoxgloveSection,
}

impl DaemonFile {
    /// Does anyone see the frames (what `render = "auto"` asks)? The window, a taker of
    /// frames (`frames_taken`: the demo's contact sheet), or the Foxglove camera
    /// (`foxglove_camera_hz` above 0, recorded or live).
    pub fn frames_seen(&self, frames_taken: bool) -> bool {
        let s = &self.service;
        let camera = s.foxglove_camera_hz > 0.0
            && (s.record_dir.is_some() || self.foxglove.listen.is_some());
        s.window || frames_taken || camera
    }
}

/// A loaded daemon configuration and the folder its relative paths start from.
#[derive(Clone, Debug, PartialEq)]
pub struct DaemonConfig {
    pub file: DaemonFile,
    pub name: String,
    pub base_dir: PathBuf,
    /// Settings that pass but switch a function off (force feedback, the ramp, real-time
    /// priority) or outlast the rig's own timeout: `check-config` lists them, `run` logs them.
    pub warnings: Vec<String>,
}

/// The daemon's configuration is read and its mistakes told as the scene file's are.
pub use crate::scene::file::ConfigError as DaemonConfigError;

/// How to make a key, for the messages that ask for one.
pub const MAKE_A_KEY: &str =
    "make one with `head -c 32 /dev/urandom | xxd -p -c 64 > rig.key` and `chmod 600 rig.key`";

/// Why a signing key file could not be used. `key` names where it was configured
/// (`[rig] udp_key_file`, `--key-file`). The message is whole: the cause is in it, not
/// chained (an error report would print it twice).
#[derive(Debug, thiserror::Error)]
pub enum KeyFileError {
    #[error("{key} = {}: cannot read: {error} ({MAKE_A_KEY})", path.display())]
    Io {
        key: String,
        path: PathBuf,
        error: std::io::Error,
    },
    #[error("{key} = {}: {error} ({MAKE_A_KEY})", path.display())]
    Bad {
        key: String,
        path: PathBuf,
        error: endobridge_protocol::KeyError,
    },
}

/// Read a signing key file (64 hex digits, surrounding whitespace ignored).
pub fn read_key_file(key: &str, path: &Path) -> Result<SigningKey, KeyFileError> {
    let bytes = std::fs::read(path).map_err(|error| KeyFileError::Io {
        key: key.into(),
        path: path.to_path_buf(),
        error,
    })?;
    // not UTF-8 is not hex either: from_hex names the first bad character
    SigningKey::from_hex(&String::from_utf8_lossy(&bytes)).map_err(|error| KeyFileError::Bad {
        key: key.into(),
        path: path.to_path_buf(),
        error,
    })
}

/// A warning when group or others may read the key file (anyone who reads it can move the
/// motors); None when only its owner can, or when it cannot be looked at.
pub fn key_file_mode_warning(key: &str, path: &Path) -> Option<String> {
    use std::os::unix::fs::PermissionsExt;
    let mode = std::fs::metadata(path).ok()?.permissions().mode() & 0o777;
    (mode & 0o044 != 0).then(|| {
        format!(
            "{key} = {}: readable by {} (mode {mode:03o}): whoever reads the key can move the \
             motors; chmod 600 {}",
            path.display(),
            match (mode & 0o040 != 0, mode & 0o004 != 0) {
                (true, true) => "group and others",
                (true, false) => "group",
                _ => "others",
            },
            path.display()
        )
    })
}

/// The range of `[rig] stale_after_ms` a rig can use (SPEC.md §8.2): HelloAck announces it
/// in 16 bits, and a device drops its force after at most 100 ms without a Contact (§4.4).
pub const STALE_AFTER_MS: std::ops::RangeInclusive<u64> = 5..=5000;

impl DaemonConfig {
    /// Parse and validate a configuration: every problem of the file in one error (one line
    /// each), not only the first; what passes but switches a function off is in `warnings`.
    pub fn parse(name: &str, text: &str, base_dir: &Path) -> Result<Self, DaemonConfigError> {
        match Self::parse_all(name, text, base_dir) {
            (Some(cfg), errors) if errors.is_empty() => Ok(cfg),
            (_, errors) => Err(DaemonConfigError::Invalid {
                file: name.into(),
                msg: errors.join(&format!("\n{name}: ")),
            }),
        }
    }

    /// The configuration as far as it could be read (None: not even as TOML), and every
    /// error found in it, for `check-config`, which goes on checking what it can.
    pub fn parse_all(name: &str, text: &str, base_dir: &Path) -> (Option<Self>, Vec<String>) {
        let mut warnings: Vec<String> = Vec::new();
        let (file, mut errors) = read_toml::<DaemonFile>(text);
        let Some(mut file) = file else {
            return (None, errors);
        };
        errors.extend(file.scope.problems());
        errors.extend(file.force.problems());
        warnings.extend(file.force.warnings());
        errors.extend(file.filter.problems());
        let r = &file.rig;
        if !STALE_AFTER_MS.contains(&r.stale_after_ms) {
            errors.push(format!(
                "[rig] stale_after_ms = {} must be between {} and {} (SPEC.md §8.2: the time \
                 without a valid frame after which force stops; HelloAck announces it)",
                r.stale_after_ms,
                STALE_AFTER_MS.start(),
                STALE_AFTER_MS.end()
            ));
        } else if r.stale_after_ms > 100 {
            warnings.push(format!(
                "[rig] stale_after_ms = {}: longer than a rig's own Contact timeout (at most 100 \
                 ms, SPEC.md §4.4): the rig drops its force before this host calls the link stale",
                r.stale_after_ms
            ));
        }
        if !(100..=10_000).contains(&r.sample_rate_hz) {
            errors.push(format!(
                "[rig] sample_rate_hz = {} must be between 100 and 10000",
                r.sample_rate_hz
            ));
        }
        if r.baud == 0 {
            errors.push("[rig] baud must be positive".into());
        }
        // a backoff of 0 retried every millisecond with the rig away: a log flood, and a
        // watchdog starved
        if !(10..=60_000).contains(&r.reconnect_initial_ms) {
            errors.push(format!(
                "[rig] reconnect_initial_ms = {} must be between 10 and 60000",
                r.reconnect_initial_ms
            ));
        } else if !(r.reconnect_initial_ms..=600_000).contains(&r.reconnect_max_ms) {
            errors.push(format!(
                "[rig] reconnect_max_ms = {} must be between reconnect_initial_ms ({}) and 600000",
                r.reconnect_max_ms, r.reconnect_initial_ms
            ));
        }
        if r.transport == TransportKind::Serial && r.device.trim().is_empty() {
            errors.push(
                "[rig] device = \"\": name the rig's serial device (e.g. /dev/endobridge-rig)"
                    .into(),
            );
        }
        if r.realtime_priority > 99 {
            errors.push(format!(
                "[rig] realtime_priority = {} must be 0 (off) or 1 to 99",
                r.realtime_priority
            ));
        } else if r.realtime_priority == 0 {
            warnings.push(
                "[rig] realtime_priority = 0: the rig thread runs at normal priority, and a \
                 loaded machine delays the force answers"
                    .into(),
            );
        }
        if !r.own_cpu {
            warnings.push(
                "[rig] own_cpu = false: the rig thread shares its CPU with the renderer (the \
                 haptic path's latency then follows the frames')"
                    .into(),
            );
        }
        if r.transport == TransportKind::Udp {
            for (k, v) in [("udp_bind", &r.udp_bind), ("udp_peer", &r.udp_peer)] {
                if let Err(e) = v.parse::<std::net::SocketAddr>() {
                    errors.push(format!("[rig] {k} = {v:?}: {e} (want ip:port)"));
                }
            }
        }
        if let Some(k) = &file.rig.udp_key_file {
            let path = resolve(base_dir, k);
            match read_key_file("[rig] udp_key_file", &path) {
                Ok(key) => file.rig.udp_key = Some(key),
                Err(e) => errors.push(e.to_string()),
            }
        }
        let c = &file.contact;
        if !(c.margin_mm.is_finite() && (0.0..=20.0).contains(&c.margin_mm)) {
            errors.push(format!(
                "[contact] margin_mm = {} must be between 0 and 20",
                c.margin_mm
            ));
        }
        let s = &file.service;
        if !(s.frame_hz.is_finite() && s.frame_hz > 0.0 && s.frame_hz <= 1000.0) {
            errors.push(format!(
                "[service] frame_hz = {} must be in (0, 1000]",
                s.frame_hz
            ));
        }
        if !(s.min_render_scale.is_finite() && (0.1..=1.0).contains(&s.min_render_scale)) {
            errors.push(format!(
                "[service] min_render_scale = {} must be between 0.1 and 1",
                s.min_render_scale
            ));
        }
        for (key, hz) in [
            ("foxglove_hz", s.foxglove_hz),
            ("foxglove_camera_hz", s.foxglove_camera_hz),
        ] {
            if !(hz.is_finite() && (0.0..=1000.0).contains(&hz)) {
                errors.push(format!(
                    "[service] {key} = {hz} must be between 0 (off) and 1000"
                ));
            }
        }
        if s.foxglove_wall_triangles > 1_000_000 {
            errors.push(format!(
                "[service] foxglove_wall_triangles = {} must be at most 1000000 (0: no wall)",
                s.foxglove_wall_triangles
            ));
        }
        if let Some(l) = &file.foxglove.listen
            && let Err(e) = listen_addr(l)
        {
            errors.push(e);
        }
        if !(1..=MAX_BACKLOG).contains(&file.foxglove.backlog) {
            errors.push(format!(
                "[foxglove] backlog = {} must be 1 to {MAX_BACKLOG} messages",
                file.foxglove.backlog
            ));
        }
        if let Some(d) = s.lod_beyond_mm
            && !(d.is_finite() && d > 0.0)
        {
            errors.push(format!(
                "[service] lod_beyond_mm = {d} must be a positive distance"
            ));
        }
        if !(0.1..=1.0).contains(&s.window_render_scale) {
            errors.push(format!(
                "[service] window_render_scale = {} must be between 0.1 and 1",
                s.window_render_scale
            ));
        }
        if s.window && s.render == RenderMode::Never {
            errors.push("[service] window = true needs render = \"auto\" or true".into());
        }
        if s.window && !cfg!(feature = "window") {
            errors.push(
                "[service] window = true: this endobridge was built without the window \
                 feature (cargo build --release --features window)"
                    .into(),
            );
        }
        if !(1..=8192).contains(&s.render_width) || !(1..=8192).contains(&s.render_height) {
            errors.push(format!(
                "[service] render_width × render_height = {} × {} must be 1 to 8192 each",
                s.render_width, s.render_height
            ));
        }
        if !(s.metrics_every_s.is_finite() && s.metrics_every_s >= 0.0) {
            errors.push(format!(
                "[service] metrics_every_s = {} must be ≥ 0",
                s.metrics_every_s
            ));
        }
        (
            Some(Self {
                file,
                name: name.into(),
                base_dir: base_dir.to_path_buf(),
                warnings,
            }),
            errors,
        )
    }

    /// [`Self::parse_all`] of a file (Err: it cannot be read).
    pub fn load_all(path: &Path) -> Result<(Option<Self>, Vec<String>), DaemonConfigError> {
        let (name, text, dir) = read_file(path)?;
        Ok(Self::parse_all(&name, &text, dir))
    }

    pub fn load(path: &Path) -> Result<Self, DaemonConfigError> {
        let (name, text, dir) = read_file(path)?;
        Self::parse(&name, &text, dir)
    }

    /// The built-in configuration: the phantom, a serial rig at the udev rule's path.
    pub fn builtin() -> Self {
        Self {
            file: DaemonFile::default(),
            name: "built-in configuration".into(),
            base_dir: PathBuf::from("."),
            warnings: Vec::new(),
        }
    }

    pub fn resolve(&self, p: &str) -> PathBuf {
        resolve(&self.base_dir, p)
    }
}

fn resolve(base_dir: &Path, p: &str) -> PathBuf {
    let p = Path::new(p);
    if p.is_absolute() {
        p.to_path_buf()
    } else {
        base_dir.join(p)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shipped_example_parses() {
        let text = include_str!("../../systemd/endobridge.toml");
        let c = DaemonConfig::parse("endobridge.toml", text, Path::new("/etc/endobridge")).unwrap();
        assert_eq!(c.file.rig.transport, TransportKind::Serial);
        assert_eq!(c.resolve("x.toml"), Path::new("/etc/endobridge/x.toml"));
    }

    #[test]
    fn errors_name_the_file_key_and_line() {
        for (text, says) in [
            (
                "[rig]\nbaud = 9600\nstale = 3\n",
                &["a.toml:", "stale", "line 3"][..],
            ),
            ("[force]\nmax_force_n = 100\n", &["max_force_n"]),
            (
                "[rig]\ntransport = \"udp\"\nudp_peer = \"nowhere\"\n",
                &["udp_peer"],
            ),
            ("[rig]\ntransport = \"usb\"\n", &["usb"]),
            ("[scope]\nbending_length_mm = 0\n", &["bending_length_mm"]),
        ] {
            let e = DaemonConfig::parse("a.toml", text, Path::new("."))
                .unwrap_err()
                .to_string();
            assert!(says.iter().all(|w| e.contains(w)), "{text:?}: {e}");
        }
        // the file's name first, as an editor's jump list reads it
        let e = DaemonConfig::parse("a.toml", "[rig]\nstale = 3\n", Path::new("."));
        assert!(e.unwrap_err().to_string().starts_with("a.toml:"));
    }

    /// Issue 20: a file with several mistakes names every one in one run, each with its key
    /// (and its line, for TOML's own); safety settings are bounded; off switches warn.
    #[test]
    fn the_smallest_render_scale_is_between_a_tenth_and_one() {
        let scale = |v: &str| {
            DaemonConfig::parse(
                "a.toml",
                &format!("[service]\nmin_render_scale = {v}\n"),
                Path::new("."),
            )
            .map(|c| c.file.service.min_render_scale)
            .map_err(|e| e.to_string())
        };
        assert_eq!(scale("0.1"), Ok(0.1));
        assert_eq!(scale("1.0"), Ok(1.0));
        for bad in ["0.09", "1.01", "0", "-0.5", "nan"] {
            let e = scale(bad).unwrap_err();
            assert!(
                e.contains("min_render_scale") && e.contains("between 0.1 and 1"),
                "{bad}: {e}"
            );
        }
        // on by default, down to a quarter of each side
        let d = ServiceSection::default();
        assert!(d.dynamic_resolution);
        assert_eq!(d.min_render_scale, 0.25);
    }

    #[test]
    fn the_foxglove_rates_and_the_walls_size_are_checked() {
        let parse = |line: &str| {
            DaemonConfig::parse("a.toml", &format!("[service]\n{line}\n"), Path::new("."))
                .map(|c| c.file.service)
                .map_err(|e| e.to_string())
        };
        for ok in [
            "foxglove_hz = 0.0",
            "foxglove_hz = 1000.0",
            "foxglove_camera_hz = 10.0",
            "foxglove_wall_triangles = 0",
            "foxglove_wall_triangles = 1000000",
        ] {
            assert!(parse(ok).is_ok(), "{ok}");
        }
        for (bad, says) in [
            (
                "foxglove_hz = -1.0",
                "foxglove_hz = -1 must be between 0 (off) and 1000",
            ),
            ("foxglove_hz = nan", "foxglove_hz = NaN"),
            ("foxglove_camera_hz = 1000.5", "foxglove_camera_hz = 1000.5"),
            (
                "foxglove_wall_triangles = 1000001",
                "must be at most 1000000",
            ),
        ] {
            let e = parse(bad).unwrap_err();
            assert!(e.contains(says), "{bad}: {e}");
        }
        let d = ServiceSection::default();
        assert_eq!(
            (
                d.foxglove_hz,
                d.foxglove_camera_hz,
                d.foxglove_wall_triangles
            ),
            (30.0, 0.0, 20_000)
        );
    }

    #[test]
    fn the_foxglove_camera_is_a_place_the_frames_are_seen() {
        let file = |text: &str| {
            DaemonConfig::parse("a.toml", text, Path::new("."))
                .unwrap()
                .file
        };
        assert!(!file("").frames_seen(false));
        assert!(file("").frames_seen(true));
        // the camera asked for, and somewhere for it to go
        let cam = "[service]\nfoxglove_camera_hz = 10.0\n";
        assert!(
            !file(cam).frames_seen(false),
            "not recorded, not live: nowhere"
        );
        assert!(file(&format!("{cam}record_dir = \"/tmp/x\"\n")).frames_seen(false));
        assert!(file(&format!("{cam}[foxglove]\nlisten = 8765\n")).frames_seen(false));
        assert!(!file("[service]\nrecord_dir = \"/tmp/x\"\n").frames_seen(false));
    }

    #[test]
    fn the_live_servers_address_is_the_loopbacks_unless_one_is_named() {
        use std::net::SocketAddr;
        let addr = |s: &str| listen_addr(s).unwrap();
        for (given, meant) in [
            ("8765", "127.0.0.1:8765"),
            (":8765", "127.0.0.1:8765"),
            ("0", "127.0.0.1:0"),
            ("0.0.0.0:9000", "0.0.0.0:9000"),
            ("[::1]:8765", "[::1]:8765"),
        ] {
            assert_eq!(addr(given), meant.parse::<SocketAddr>().unwrap(), "{given}");
        }
        assert!(addr("localhost:8765").ip().is_loopback());
        for (bad, says) in [
            ("65536", "port 65536 is past 65535"),
            ("127.0.0.1:99999", "port 99999 is past 65535"),
            ("eth0", "an interface's name such as \"eth0\" is not taken"),
            ("::1", "listen"),
            ("::8765", "listen"),
            ("8765:", "listen"),
            ("no.such.host.invalid:8765", "listen"),
            ("", "listen"),
        ] {
            let e = listen_addr(bad).unwrap_err();
            assert!(
                e.starts_with("[foxglove] listen = ") && e.contains("a port alone"),
                "{bad}: {e}"
            );
            assert!(e.contains(says), "{bad}: {e}");
        }
        let parse = |text: &str| {
            DaemonConfig::parse("a.toml", text, Path::new("."))
                .map(|c| c.file.foxglove)
                .map_err(|e| e.to_string())
        };
        assert_eq!(parse("").unwrap(), FoxgloveSection::default());
        assert_eq!(FoxgloveSection::default().listen, None, "off by default");
        let f = parse("[foxglove]\nlisten = \"8765\"\nbacklog = 16\n").unwrap();
        assert_eq!((f.listen.as_deref(), f.backlog), (Some("8765"), 16));
        // a bare number is a port
        let f = parse("[foxglove]\nlisten = 8765\n").unwrap();
        assert_eq!(f.listen.as_deref(), Some("8765"));
        let e = parse("[foxglove]\nlisten = 70000\n").unwrap_err();
        assert!(e.contains("port 70000 is past 65535"), "{e}");
        for (bad, says) in [
            ("[foxglove]\nlisten = \"x\"\n", "[foxglove] listen = \"x\""),
            (
                "[foxglove]\nbacklog = 0\n",
                "backlog = 0 must be 1 to 10000",
            ),
            (
                "[foxglove]\nbacklog = 10001\n",
                "backlog = 10001 must be 1 to 10000",
            ),
            ("[foxglove]\nport = 1\n", "port"),
        ] {
            let e = parse(bad).unwrap_err();
            assert!(e.contains(says), "{bad}: {e}");
        }
    }

    #[test]
    fn every_mistake_of_a_file_is_named_in_one_run() {
        let text = "[rig]\nstale_after_ms = 100000\nbaud = \"fast\"\nstale = 3\n\
                    [force]\nstiffness_n_per_mm = 0\nmax_force_n = 50\n\
                    [nonsense]\nx = 1\n\
                    [service]\nframe_hz = 0\n";
        let (cfg, errors) = DaemonConfig::parse_all("a.toml", text, Path::new("."));
        let all = errors.join("\n");
        for (what, line) in [("baud", Some(3)), ("stale", Some(4)), ("nonsense", Some(8))] {
            assert!(
                errors
                    .iter()
                    .any(|e| e.contains(what)
                        && line.is_none_or(|l| e.contains(&format!("line {l}")))),
                "{what}: {all}"
            );
        }
        for key in [
            "[rig] stale_after_ms = 100000 must be between 5 and 5000",
            "[force] max_force_n = 50",
            "[service] frame_hz = 0",
        ] {
            assert!(all.contains(key), "{key}: {all}");
        }
        assert_eq!(errors.len(), 6, "{all}");
        let cfg = cfg.expect("read as far as it goes");
        assert!(
            cfg.warnings
                .iter()
                .any(|w| w.contains("stiffness_n_per_mm = 0")),
            "{:?}",
            cfg.warnings
        );
        // parse gives them all in one error, a line each, each naming the file
        let e = DaemonConfig::parse("a.toml", text, Path::new("."))
            .unwrap_err()
            .to_string();
        assert_eq!(e.matches("a.toml: ").count(), 6, "{e}");
        // the edges of stale_after_ms, and the warning past a rig's own timeout
        let stale = |v: u64| {
            DaemonConfig::parse(
                "s.toml",
                &format!("[rig]\nstale_after_ms = {v}\n"),
                Path::new("."),
            )
        };
        for bad in [0, 4, 5001, 100_000] {
            assert!(
                stale(bad)
                    .unwrap_err()
                    .to_string()
                    .contains("between 5 and 5000"),
                "{bad}"
            );
        }
        assert!(stale(5).unwrap().warnings.is_empty());
        assert!(stale(100).unwrap().warnings.is_empty());
        let w = stale(101).unwrap().warnings;
        assert!(w.len() == 1 && w[0].contains("Contact timeout"), "{w:?}");
        assert!(stale(5000).is_ok());
        // the shipped example passes without a warning
        let shipped = DaemonConfig::parse(
            "e.toml",
            include_str!("../../systemd/endobridge.toml"),
            Path::new("/etc/endobridge"),
        )
        .unwrap();
        assert!(shipped.warnings.is_empty(), "{:?}", shipped.warnings);
        // broken TOML: named with its line, and the file refused
        let (_, errors) = DaemonConfig::parse_all("b.toml", "[rig\nbaud = 1\n", Path::new("."));
        assert!(
            errors.len() == 1 && errors[0].contains("line 1"),
            "{errors:?}"
        );
        assert!(DaemonConfig::parse("b.toml", "[rig\n", Path::new(".")).is_err());
    }

    #[test]
    fn render_is_auto_by_default_and_takes_true_false_or_auto_only() {
        let parse = |t: &str| DaemonConfig::parse("r.toml", t, Path::new("."));
        let mode = |t: &str| parse(t).map(|c| c.file.service.render);
        assert_eq!(mode("").unwrap(), RenderMode::Auto);
        assert_eq!(
            mode("[service]\nrender = \"auto\"\n").unwrap(),
            RenderMode::Auto
        );
        assert_eq!(
            mode("[service]\nrender = true\n").unwrap(),
            RenderMode::Always
        );
        assert_eq!(
            mode("[service]\nrender = false\n").unwrap(),
            RenderMode::Never
        );
        for bad in ["\"always\"", "1", "\"\""] {
            let e = parse(&format!("[service]\nrender = {bad}\n"))
                .unwrap_err()
                .to_string();
            assert!(e.contains("render") && e.contains("auto"), "{bad}: {e}");
        }
        // auto renders only where the frames are seen
        assert!(!RenderMode::Auto.renders(false) && RenderMode::Auto.renders(true));
        assert!(RenderMode::Always.renders(false) && !RenderMode::Never.renders(true));
    }

    #[test]
    fn the_window_keys_are_checked() {
        let parse = |t: &str| DaemonConfig::parse("w.toml", t, Path::new("."));
        let e = parse("[service]\nwindow_render_scale = 2.0\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("window_render_scale"), "{e}");
        let e = parse("[service]\nwindow = true\nrender = false\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("window") && e.contains("render"), "{e}");
        let windowed = parse("[service]\nwindow = true\nwindow_monitor = \"HDMI-1\"\n");
        if cfg!(feature = "window") {
            let c = windowed.unwrap();
            assert_eq!(c.file.service.window_monitor.as_deref(), Some("HDMI-1"));
        } else {
            let e = windowed.unwrap_err().to_string();
            assert!(e.contains("--features window"), "{e}");
        }
        let e = parse("[service]\nlod_beyond_mm = -1.0\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("lod_beyond_mm"), "{e}");
        let c = parse("[service]\nvertex_layout = \"two-pass\"\n").unwrap();
        assert_eq!(
            c.file.service.vertex_layout,
            crate::render::VertexLayout::TwoPass
        );
    }
}
