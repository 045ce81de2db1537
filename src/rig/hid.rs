//! USB HID (SPEC.md §7): frame bodies in 64-byte reports, pure and tested on recorded
//! reports; the hidapi adapter (pure-Rust Linux backend) reads on its own thread, since
//! hidapi calls block.
//!
//! A report is `report id | segment byte | 62 body bytes`, zero-padded to 64: the same
//! segmentation as CAN with 62-byte chunks (a RigSample body fits in one report). Input
//! reports (device → host) have id 0x01, output reports id 0x02.

use super::can::{Reassembler, SegmentError, body_of_wire, hand_out, segment, wire_of_body};
use endobridge_protocol::Frame;

pub const REPORT_LEN: usize = 64;
pub const INPUT_REPORT_ID: u8 = 0x01;
pub const OUTPUT_REPORT_ID: u8 = 0x02;
/// Body bytes per report.
pub const HID_CHUNK: usize = REPORT_LEN - 2;

/// The reports that carry one body.
pub fn reports(body: &[u8], report_id: u8) -> Vec<[u8; REPORT_LEN]> {
    segment(body, HID_CHUNK)
        .into_iter()
        .map(|s| {
            let mut r = [0u8; REPORT_LEN];
            r[0] = report_id;
            r[1..1 + s.len()].copy_from_slice(&s);
            r
        })
        .collect()
}

/// Reassembles frames from input reports (reports of other ids are ignored).
#[derive(Clone, Debug, Default)]
pub struct ReportReader {
    re: Reassembler,
}

impl ReportReader {
    pub fn push(&mut self, report: &[u8]) -> Option<Result<Frame, SegmentError>> {
        match report.split_first() {
            Some((&INPUT_REPORT_ID, rest)) => self.re.push(rest),
            _ => None,
        }
    }
    /// The last body completed, for adapters that forward bytes.
    pub fn last_body(&self) -> &[u8] {
        self.re.last_body()
    }
}

/// The hidapi adapter: a [`super::transport::Transport`] over a HID device, whose reads yield
/// COBS wire frames so the link runner works unchanged. A thread owns the device.
pub struct HidTransport {
    rx: tokio::sync::mpsc::Receiver<std::io::Result<Vec<u8>>>,
    tx: std::sync::mpsc::Sender<[u8; REPORT_LEN]>,
    name: String,
    pending: Vec<u8>,
}

impl HidTransport {
    pub fn open(vid: u16, pid: u16) -> std::io::Result<Self> {
        let api = hidapi::HidApi::new().map_err(|e| std::io::Error::other(format!("HID: {e}")))?;
        let dev = api
            .open(vid, pid)
            .map_err(|e| std::io::Error::other(format!("HID {vid:04x}:{pid:04x}: {e}")))?;
        let (in_tx, rx) = tokio::sync::mpsc::channel(1024);
        let (tx, out_rx) = std::sync::mpsc::channel::<[u8; REPORT_LEN]>();
        std::thread::spawn(move || {
            let mut reader = ReportReader::default();
            let mut buf = [0u8; REPORT_LEN];
            loop {
                while let Ok(r) = out_rx.try_recv() {
                    if dev.write(&r).is_err() {
                        let _ = in_tx.blocking_send(Err(std::io::Error::from(
                            std::io::ErrorKind::BrokenPipe,
                        )));
                        return;
                    }
                }
                match dev.read_timeout(&mut buf, 2) {
                    Ok(0) => {}
                    Ok(n) => {
                        if reader.push(&buf[..n]).is_some() {
                            if in_tx
                                .blocking_send(Ok(wire_of_body(reader.last_body())))
                                .is_err()
                            {
                                return;
                            }
                        }
                    }
                    Err(e) => {
                        let _ =
                            in_tx.blocking_send(Err(std::io::Error::other(format!("HID: {e}"))));
                        return;
                    }
                }
            }
        });
        Ok(Self {
            rx,
            tx,
            name: format!("HID {vid:04x}:{pid:04x}"),
            pending: Vec::new(),
        })
    }
}

impl super::transport::Transport for HidTransport {
    async fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        while self.pending.is_empty() {
            match self.rx.recv().await {
                Some(Ok(w)) => self.pending = w,
                Some(Err(e)) => return Err(e),
                None => return Ok(0),
            }
        }
        Ok(hand_out(&mut self.pending, buf))
    }

    async fn write_frame(&mut self, frame: &[u8]) -> std::io::Result<()> {
        for rep in reports(&body_of_wire(frame)?, OUTPUT_REPORT_ID) {
            self.tx
                .send(rep)
                .map_err(|_| std::io::Error::from(std::io::ErrorKind::BrokenPipe))?;
        }
        Ok(())
    }

    fn describe(&self) -> String {
        self.name.clone()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use endobridge_protocol::{ErrorMsg, MAX_BODY, Message, RigSample, encode_body};

    fn body(m: &Message, seq: u16) -> Vec<u8> {
        let mut b = [0u8; MAX_BODY];
        let n = encode_body(seq, 1, m, &mut b).unwrap();
        b[..n].to_vec()
    }

    #[test]
    fn a_sample_fits_one_report_and_long_frames_span_several() {
        let s = body(
            &Message::RigSample(RigSample {
                insertion_counts: 5,
                ..Default::default()
            }),
            1,
        );
        let r = reports(&s, INPUT_REPORT_ID);
        assert_eq!(r.len(), 1);
        assert_eq!((r[0][0], r[0][1]), (INPUT_REPORT_ID, 0x80));
        let e = body(&Message::Error(ErrorMsg::new(3, &"x".repeat(64))), 2);
        let r2 = reports(&e, INPUT_REPORT_ID);
        assert_eq!(r2.len(), 2);
        // recorded reports, with an output report and a foreign id interleaved
        let mut rd = ReportReader::default();
        let mut got = Vec::new();
        let mut other = [0u8; REPORT_LEN];
        other[0] = 0x07;
        for rep in r.iter().chain([&other]).chain(r2.iter()) {
            got.extend(rd.push(rep));
        }
        assert_eq!(got.len(), 2);
        assert_eq!(got[0].unwrap().header.seq, 1);
        assert!(matches!(got[1].unwrap().message, Message::Error(m) if m.len == 64));
    }
}
