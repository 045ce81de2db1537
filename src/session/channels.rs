//! A session's channels, once: their topics, encodings and schemas ([`table`]) and what each
//! [`Event`] is on them ([`message`]). The recording's writer adds them in this order (the
//! channel ids 1, 2, …; `/rig/rx` is [`super::RX_CHANNEL`]) and the live server (`live.rs`,
//! issue 24 §2) advertises the same, so a laptop watching the cabinet and the file written
//! beside it hold the same messages.

use super::{Event, foxglove};
use std::borrow::Cow;

/// One channel: its topic, its message encoding and its schema (none for raw bytes).
#[derive(Clone, Debug)]
pub struct Channel {
    pub topic: &'static str,
    pub encoding: &'static str,
    pub schema: Option<::foxglove::Schema>,
}

/// The raw bytes' encoding.
pub const RAW: &str = "application/octet-stream";

/// endobridge's own JSON channels: topic, schema name, JSON schema.
const JSON: [(&str, &str, &str); 6] = [
    (
        "/rig/sample",
        "endobridge.RigSample",
        r#"{"type":"object","properties":{"seq":{"type":"integer"},"insertion_counts":{"type":"integer"},"roll_counts":{"type":"integer"},"knob_ud_counts":{"type":"integer"},"knob_lr_counts":{"type":"integer"},"buttons":{"type":"integer"},"status":{"type":"integer"}}}"#,
    ),
    (
        "/rig/contact",
        "endobridge.Contact",
        r#"{"type":"object","properties":{"answers_seq":{"type":"integer"},"in_contact":{"type":"boolean"},"depth_um":{"type":"integer"},"force_mn":{"type":"integer"},"normal_q15":{"type":"array"}}}"#,
    ),
    (
        "/rig/clock",
        "endobridge.Clock",
        r#"{"type":"object","properties":{"offset_us":{"type":"integer"},"round_trip_us":{"type":"integer"}}}"#,
    ),
    (
        "/case/state",
        "endobridge.CaseState",
        r#"{"type":"object","properties":{"buttons":{"type":"integer"},"distension":{"type":"number"},"soil":{"type":"number"},"time_s":{"type":"number"},"lake_mm":{"type":"number"},"submerged":{"type":"boolean"}}}"#,
    ),
    (
        "/render/frame",
        "endobridge.Frame",
        r#"{"type":"object","properties":{"width":{"type":"integer"},"height":{"type":"integer"},"ms":{"type":"number"},"motion_to_photon_us":{"type":"integer"},"cpu_us":{"type":"number"},"redout":{"type":"boolean"}}}"#,
    ),
    (
        "/rig/link",
        "endobridge.LinkCounters",
        r#"{"type":"object","properties":{"frames":{"type":"integer"},"samples":{"type":"integer"},"crc_errors":{"type":"integer"},"decode_errors":{"type":"integer"},"resyncs":{"type":"integer"},"version_errors":{"type":"integer"},"unknown_messages":{"type":"integer"},"bad_payloads":{"type":"integer"},"sequence_gaps":{"type":"integer"},"duplicates":{"type":"integer"},"stale_events":{"type":"integer"},"reconnects":{"type":"integer"},"hello_requests":{"type":"integer"},"errors_sent":{"type":"integer"},"auth_failures":{"type":"integer"},"auth_unexpected":{"type":"integer"},"resumes":{"type":"integer"},"resume_refused":{"type":"integer"},"stale_input_bytes":{"type":"integer"}}}"#,
    ),
];

/// The index in [`table`] of the first Foxglove channel (`foxglove::Topic::Tip`); the
/// others follow in `Topic::ALL`'s order.
pub const FOXGLOVE_FIRST: usize = 2 + JSON.len();

/// How many channels a session has.
pub const COUNT: usize = FOXGLOVE_FIRST + foxglove::TOPICS.len();

/// Every channel, in the order the writer adds them: `/rig/rx`, `/rig/tx`, the JSON
/// channels, then Foxglove's.
pub fn table() -> Vec<Channel> {
    let raw = |topic| Channel {
        topic,
        encoding: RAW,
        schema: None,
    };
    let mut t = vec![raw("/rig/rx"), raw("/rig/tx")];
    t.extend(JSON.iter().map(|(topic, name, schema)| Channel {
        topic,
        encoding: "json",
        schema: Some(::foxglove::Schema::new(
            *name,
            "jsonschema",
            schema.as_bytes().to_vec(),
        )),
    }));
    t.extend(foxglove::Topic::ALL.iter().map(|&k| Channel {
        topic: foxglove::TOPICS[k as usize].0,
        encoding: k.encoding(),
        schema: Some(foxglove::schema(k)),
    }));
    debug_assert_eq!(t.len(), COUNT);
    t
}

/// An event as a message: its channel (an index into [`table`]), its log time (the host's
/// µs), its publish time (the device's µs where it has one) and its bytes.
#[derive(Clone, Debug, PartialEq)]
pub struct Message<'a> {
    pub channel: usize,
    pub log_us: u64,
    pub publish_us: u64,
    pub data: Cow<'a, [u8]>,
}

/// What `ev` is on the session's channels.
pub fn message(ev: &Event) -> Message<'_> {
    let json = |channel, log_us, publish_us, j: String| Message {
        channel,
        log_us,
        publish_us,
        data: Cow::Owned(j.into_bytes()),
    };
    match ev {
        Event::Rx { host_us, bytes } => Message {
            channel: 0,
            log_us: *host_us,
            publish_us: *host_us,
            data: Cow::Borrowed(bytes),
        },
        Event::Tx { host_us, bytes } => Message {
            channel: 1,
            log_us: *host_us,
            publish_us: *host_us,
            data: Cow::Borrowed(bytes),
        },
        Event::Sample {
            host_us,
            device_us,
            seq: s,
            sample: m,
        } => json(
            2,
            *host_us,
            *device_us,
            format!(
                r#"{{"seq":{s},"insertion_counts":{},"roll_counts":{},"knob_ud_counts":{},"knob_lr_counts":{},"buttons":{},"status":{}}}"#,
                m.insertion_counts,
                m.roll_counts,
                m.knob_ud_counts,
                m.knob_lr_counts,
                m.buttons,
                m.status
            ),
        ),
        Event::Contact {
            host_us,
            contact: c,
        } => json(
            3,
            *host_us,
            *host_us,
            format!(
                r#"{{"answers_seq":{},"in_contact":{},"depth_um":{},"force_mn":{},"normal_q15":[{},{},{}]}}"#,
                c.answers_seq,
                c.flags & endobridge_protocol::contact_flags::IN_CONTACT != 0,
                c.depth_um,
                c.force_mn,
                c.normal_q15[0],
                c.normal_q15[1],
                c.normal_q15[2]
            ),
        ),
        Event::Clock {
            host_us,
            offset_us,
            round_trip_us,
        } => json(
            4,
            *host_us,
            *host_us,
            format!(r#"{{"offset_us":{offset_us},"round_trip_us":{round_trip_us}}}"#),
        ),
        Event::Case { host_us, state } => json(
            5,
            *host_us,
            state.device_us,
            format!(
                r#"{{"buttons":{},"distension":{:.6},"soil":{:.6},"time_s":{:.6},"lake_mm":{:.4},"submerged":{}}}"#,
                state.buttons,
                state.distension,
                state.soil,
                state.time_s,
                state.lake_mm,
                state.submerged
            ),
        ),
        Event::Frame {
            host_us,
            device_us,
            width,
            height,
            ms,
            motion_to_photon_us,
            cpu_us,
            redout,
        } => json(
            6,
            *host_us,
            *device_us,
            format!(
                r#"{{"width":{width},"height":{height},"ms":{ms:.3},"motion_to_photon_us":{motion_to_photon_us},"cpu_us":{cpu_us:.1},"redout":{redout}}}"#
            ),
        ),
        Event::Link { host_us, json } => Message {
            channel: 7,
            log_us: *host_us,
            publish_us: *host_us,
            data: Cow::Borrowed(json),
        },
        Event::Foxglove {
            host_us,
            topic,
            data,
        } => Message {
            channel: FOXGLOVE_FIRST + *topic as usize,
            log_us: *host_us,
            publish_us: *host_us,
            data: Cow::Borrowed(data),
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_table_names_each_topic_once_and_rx_first() {
        let t = table();
        assert_eq!(t.len(), COUNT);
        assert_eq!(t[0].topic, "/rig/rx");
        let mut topics: Vec<_> = t.iter().map(|c| c.topic).collect();
        topics.sort();
        topics.dedup();
        assert_eq!(topics.len(), COUNT);
        for (k, topic) in foxglove::Topic::ALL.iter().enumerate() {
            assert_eq!(
                t[FOXGLOVE_FIRST + k].topic,
                foxglove::TOPICS[*topic as usize].0
            );
        }
        // every JSON schema parses
        for c in &t[2..FOXGLOVE_FIRST] {
            let s = c.schema.as_ref().unwrap();
            let v: serde_json::Value = serde_json::from_slice(&s.data).unwrap();
            assert_eq!(v["type"], "object", "{}", c.topic);
        }
    }

    #[test]
    fn the_link_counters_schema_names_every_counter() {
        let t = table();
        let link = t.iter().find(|c| c.topic == "/rig/link").unwrap();
        let schema: serde_json::Value =
            serde_json::from_slice(&link.schema.as_ref().unwrap().data).unwrap();
        let json = crate::rig::link::LinkCounters {
            samples: 7,
            ..Default::default()
        }
        .to_json();
        let v: serde_json::Value = serde_json::from_slice(&json).unwrap();
        let keys = |o: &serde_json::Value| {
            let mut k: Vec<String> = o.as_object().unwrap().keys().cloned().collect();
            k.sort();
            k
        };
        assert_eq!(keys(&schema["properties"]), keys(&v));
        assert_eq!(v["samples"], 7);
    }

    #[test]
    fn each_event_lands_on_its_topic_with_its_times() {
        let t = table();
        // the JSON channels' numbers as the match gives them
        for (k, (topic, ..)) in JSON.iter().enumerate() {
            assert_eq!(t[2 + k].topic, *topic);
        }
        let e = Event::Link {
            host_us: 3,
            json: bytes::Bytes::from_static(b"{}"),
        };
        assert_eq!(t[message(&e).channel].topic, "/rig/link");
        let e = Event::Clock {
            host_us: 7,
            offset_us: -3,
            round_trip_us: 40,
        };
        let m = message(&e);
        assert_eq!(t[m.channel].topic, "/rig/clock");
        assert_eq!((m.log_us, m.publish_us), (7, 7));
        assert_eq!(&*m.data, br#"{"offset_us":-3,"round_trip_us":40}"#);
        let e = Event::Foxglove {
            host_us: 9,
            topic: foxglove::Topic::Camera,
            data: bytes::Bytes::from_static(b"jpeg"),
        };
        let m = message(&e);
        assert_eq!(t[m.channel].topic, "/scope/camera");
        assert!(matches!(m.data, Cow::Borrowed(b"jpeg")));
    }
}
