//! CAN: how protocol frames ride on CAN (SPEC.md §6), pure and tested, plus the socketcan
//! adapter (compiled always; its test runs only where a `vcan0` exists) and the reader of
//! `candump -L` logs (socketcan's dump module) for recorded CAN streams.
//!
//! A frame *body* (header, payload, CRC; no COBS, CAN has its own framing) is cut into
//! segments: byte 0 of each CAN data field is `0x80 | 0` for the first segment and the
//! segment index (1..127, wrapping) for the rest; the other bytes (7 for classic CAN, 63 for
//! CAN FD) carry the body. The header's length field tells the receiver when the body is
//! complete; the CRC then checks it as on every other transport. Fixed identifiers:
//! 0x510 device → host, 0x520 host → device (11-bit).

use endobridge_protocol::{Frame, HEADER_LEN};

use endobridge_protocol::MAX_BODY;
pub use endobridge_protocol::can::{
    CLASSIC_CHUNK, DEVICE_TO_HOST_ID, FD_CHUNK, HOST_TO_DEVICE_ID, Reassembler, SegmentError,
};

/// Cut a body into CAN data fields of at most `chunk + 1` bytes (the protocol crate's
/// segmentation, as owned vectors).
pub fn segment(body: &[u8], chunk: usize) -> Vec<Vec<u8>> {
    endobridge_protocol::can::segments(body, chunk)
        .map(|(d, n)| d[..n].to_vec())
        .collect()
}

/// The body inside a COBS wire frame (for transports that carry bodies).
pub(crate) fn body_of_wire(frame: &[u8]) -> std::io::Result<Vec<u8>> {
    let end = frame.iter().position(|b| *b == 0).unwrap_or(frame.len());
    let mut body = [0u8; MAX_BODY + 8];
    let r = cobs::decode(&frame[..end], &mut body)
        .map_err(|_| std::io::Error::other("not a COBS frame"))?;
    Ok(body[..r.frame_size()].to_vec())
}

/// Hand out as much of a whole wire frame waiting in `pending` as `buf` holds (a
/// transport's `read` of a frame that arrived in one piece: a CAN reassembly, a HID report).
pub(crate) fn hand_out(pending: &mut Vec<u8>, buf: &mut [u8]) -> usize {
    let n = pending.len().min(buf.len());
    buf[..n].copy_from_slice(&pending[..n]);
    pending.drain(..n);
    n
}

/// A body as a COBS wire frame, so the link runner's decoder sees what a serial line gives.
pub(crate) fn wire_of_body(body: &[u8]) -> Vec<u8> {
    let mut w = vec![0u8; cobs::max_encoding_length(body.len()) + 1];
    let k = cobs::encode(body, &mut w);
    w.truncate(k);
    w.push(0);
    w
}

/// Frames sent device → host in a `candump -L` log, with their log time in µs.
pub fn read_candump(text: &str) -> Result<Vec<(u64, Result<Frame, SegmentError>)>, String> {
    use socketcan::EmbeddedFrame;
    let mut rdr = socketcan::dump::Reader::from_reader(text.as_bytes());
    let mut re = Reassembler::default();
    let mut out = Vec::new();
    loop {
        let rec = match rdr.next_record() {
            Ok(Some(r)) => r,
            Ok(None) => break,
            Err(e) => return Err(format!("candump log: {e}")),
        };
        let (id, data): (u32, Vec<u8>) = match &rec.frame {
            socketcan::CanAnyFrame::Normal(f) => (raw_id(f.id()), f.data().to_vec()),
            socketcan::CanAnyFrame::Fd(f) => (raw_id(f.id()), f.data().to_vec()),
            _ => continue,
        };
        if id == DEVICE_TO_HOST_ID
            && let Some(r) = re.push(&data)
        {
            out.push((rec.t_us, r));
        }
    }
    Ok(out)
}

fn raw_id(id: socketcan::Id) -> u32 {
    match id {
        socketcan::Id::Standard(s) => s.as_raw() as u32,
        socketcan::Id::Extended(e) => e.as_raw(),
    }
}

/// `candump -L` lines for a body sent device → host (classic CAN), for fixtures and tests.
pub fn candump_lines(iface: &str, t_us: u64, body: &[u8]) -> String {
    let mut s = String::new();
    for (i, d) in segment(body, CLASSIC_CHUNK).iter().enumerate() {
        let hex: String = d.iter().map(|b| format!("{b:02X}")).collect();
        let t = t_us + i as u64 * 100;
        s.push_str(&format!(
            "({}.{:06}) {iface} {DEVICE_TO_HOST_ID:03X}#{hex}\n",
            t / 1_000_000,
            t % 1_000_000
        ));
    }
    s
}

/// The socketcan adapter: a [`super::transport::Transport`] whose reads yield COBS wire
/// frames reassembled from CAN, so the link runner works unchanged.
pub struct CanTransport {
    socket: socketcan::tokio::CanSocket,
    iface: String,
    re: Reassembler,
    pending: Vec<u8>,
}

impl CanTransport {
    pub fn open(iface: &str) -> std::io::Result<Self> {
        let socket = socketcan::tokio::CanSocket::open(iface)
            .map_err(|e| std::io::Error::other(format!("CAN {iface}: {e}")))?;
        Ok(Self {
            socket,
            iface: iface.into(),
            re: Reassembler::default(),
            pending: Vec::new(),
        })
    }
}

impl super::transport::Transport for CanTransport {
    async fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        use socketcan::EmbeddedFrame;
        while self.pending.is_empty() {
            let f = self.socket.read_frame().await?;
            if raw_id(f.id()) != DEVICE_TO_HOST_ID {
                continue;
            }
            // a lost segment is a lost frame: hand the runner a frame that fails its CRC,
            // so it is counted like any other corrupt frame
            let body: Vec<u8> = match self.re.push(f.data()) {
                None => continue,
                Some(Ok(_)) | Some(Err(SegmentError::Frame(_))) => self.re.last_body().to_vec(),
                Some(Err(_)) => vec![1; HEADER_LEN + 4],
            };
            self.pending = wire_of_body(&body);
        }
        Ok(hand_out(&mut self.pending, buf))
    }

    async fn write_frame(&mut self, frame: &[u8]) -> std::io::Result<()> {
        for d in segment(&body_of_wire(frame)?, CLASSIC_CHUNK) {
            let id = socketcan::StandardId::new(HOST_TO_DEVICE_ID as u16).expect("11-bit id");
            let f = <socketcan::CanFrame as socketcan::EmbeddedFrame>::new(id, &d)
                .expect("8 data bytes at most");
            self.socket.write_frame(f).await?;
        }
        Ok(())
    }

    fn describe(&self) -> String {
        format!("CAN {}", self.iface)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use endobridge_protocol::{Message, RigSample, encode_body};

    fn body(seq: u16) -> Vec<u8> {
        let mut b = [0u8; MAX_BODY];
        let n = encode_body(
            seq,
            9,
            &Message::RigSample(RigSample {
                insertion_counts: seq as i32,
                ..Default::default()
            }),
            &mut b,
        )
        .unwrap();
        b[..n].to_vec()
    }

    #[test]
    fn classic_and_fd_segments_reassemble() {
        for chunk in [CLASSIC_CHUNK, FD_CHUNK] {
            let b = body(3);
            let segs = segment(&b, chunk);
            assert_eq!(segs.len(), b.len().div_ceil(chunk));
            assert!(segs.iter().all(|s| s.len() <= chunk + 1));
            let mut re = Reassembler::default();
            let mut got = None;
            for s in &segs {
                if let Some(r) = re.push(s) {
                    got = Some(r);
                }
            }
            let f = got.unwrap().unwrap();
            assert_eq!(f.header.seq, 3);
        }
    }

    #[test]
    fn a_lost_segment_loses_one_frame_only() {
        let mut re = Reassembler::default();
        let a = segment(&body(1), CLASSIC_CHUNK);
        let b = segment(&body(2), CLASSIC_CHUNK);
        let mut results = Vec::new();
        for (i, s) in a.iter().enumerate() {
            if i != 2 {
                results.extend(re.push(s));
            }
        }
        for s in &b {
            results.extend(re.push(s));
        }
        assert_eq!(results.len(), 2, "{results:?}");
        assert_eq!(results[0], Err(SegmentError::OutOfOrder));
        assert_eq!(results[1].unwrap().header.seq, 2);
    }

    #[test]
    fn candump_log_replays() {
        let mut log = String::new();
        for i in 0..5u16 {
            log.push_str(&candump_lines(
                "vcan0",
                1_000_000 + i as u64 * 1000,
                &body(i),
            ));
        }
        log.push_str("(1.999999) vcan0 123#DEADBEEF\n"); // other traffic on the bus
        let frames = read_candump(&log).unwrap();
        assert_eq!(frames.len(), 5);
        for (i, (t, f)) in frames.iter().enumerate() {
            assert_eq!(f.unwrap().header.seq, i as u16);
            assert!(*t >= 1_000_000);
        }
        assert!(read_candump("(1.0) vcan0 510#XYZ\n").is_err());
    }

    #[test]
    fn socketcan_adapter_on_vcan0_or_skip() {
        if !std::path::Path::new("/sys/class/net/vcan0").exists() {
            eprintln!(
                "skipped: no vcan0 on this machine (modprobe vcan; ip link add vcan0 type vcan; ip link set vcan0 up)"
            );
            return;
        }
        let rt = tokio::runtime::Runtime::new().unwrap();
        rt.block_on(async {
            use crate::rig::transport::Transport;
            let mut t = CanTransport::open("vcan0").unwrap();
            let tx = socketcan::tokio::CanSocket::open("vcan0").unwrap();
            for s in segment(&body(4), CLASSIC_CHUNK) {
                let id = socketcan::StandardId::new(DEVICE_TO_HOST_ID as u16).unwrap();
                tx.write_frame(
                    <socketcan::CanFrame as socketcan::EmbeddedFrame>::new(id, &s).unwrap(),
                )
                .await
                .unwrap();
            }
            let mut buf = [0u8; 512];
            let n = t.read(&mut buf).await.unwrap();
            let mut d = endobridge_protocol::Decoder::new();
            let mut got = Vec::new();
            d.push_slice(&buf[..n], |r| got.push(r));
            assert_eq!(got[0].unwrap().header.seq, 4);
        });
    }
}
