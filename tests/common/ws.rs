//! A Foxglove WebSocket client, written from Foxglove's published protocol description
//! (foxglove/ws-protocol, `docs/spec.md`; the SDK names the subprotocol `foxglove.sdk.v1`):
//! the server's JSON `serverInfo` and `advertise`, the client's `subscribe`, and the binary
//! Message Data frames (opcode 0x01, subscription id u32 LE, log time u64 LE ns, payload).
#![allow(dead_code)]

use base64::Engine;
use std::net::TcpStream;
use std::time::{Duration, Instant};
use tungstenite::{Message, WebSocket, client::IntoClientRequest};

/// A channel as the server advertised it.
#[derive(Clone, Debug)]
pub struct Advertised {
    pub id: u64,
    pub topic: String,
    pub encoding: String,
    pub schema_name: String,
    pub schema_encoding: String,
    /// The schema's bytes (base64 decoded for a binary schema encoding such as protobuf).
    pub schema: Vec<u8>,
}

/// One Message Data frame.
#[derive(Clone, Debug)]
pub struct Data {
    pub subscription: u32,
    pub log_time_ns: u64,
    pub payload: Vec<u8>,
}

pub struct Client {
    pub ws: WebSocket<TcpStream>,
    pub server_info: serde_json::Value,
    pub channels: Vec<Advertised>,
    /// The server closed the connection (it stopped, or it dropped this client).
    pub closed: bool,
}

impl Client {
    /// Connect and read the server's info and its advertisements (until `want` channels are
    /// known or `wait` has passed).
    pub fn connect(port: u16, want: usize, wait: Duration) -> Client {
        let t = Instant::now();
        let tcp = loop {
            match TcpStream::connect(("127.0.0.1", port)) {
                Ok(s) => break s,
                Err(e) if t.elapsed() < wait => {
                    let _ = e;
                    std::thread::sleep(Duration::from_millis(50));
                }
                Err(e) => panic!("no server on port {port}: {e}"),
            }
        };
        tcp.set_read_timeout(Some(Duration::from_millis(200)))
            .unwrap();
        let mut req = format!("ws://127.0.0.1:{port}/")
            .into_client_request()
            .unwrap();
        req.headers_mut()
            .insert("Sec-WebSocket-Protocol", "foxglove.sdk.v1".parse().unwrap());
        let (ws, resp) = tungstenite::client::client(req, tcp).expect("the handshake");
        assert_eq!(
            resp.headers()
                .get("sec-websocket-protocol")
                .map(|v| v.to_str().unwrap()),
            Some("foxglove.sdk.v1"),
            "the server agrees on the subprotocol"
        );
        let mut c = Client {
            ws,
            server_info: serde_json::Value::Null,
            channels: Vec::new(),
            closed: false,
        };
        while (c.server_info.is_null() || c.channels.len() < want)
            && t.elapsed() < wait
            && !c.closed
        {
            c.next(|_| ());
        }
        c
    }

    /// Read one frame (or time out after the socket's 200 ms): JSON control messages update
    /// the server info and the channels; a data frame goes to `data`. False on a timeout and
    /// once the server has closed the connection.
    pub fn next(&mut self, mut data: impl FnMut(Data)) -> bool {
        match self.ws.read() {
            Ok(Message::Text(t)) => {
                let v: serde_json::Value = serde_json::from_str(t.as_str()).unwrap();
                match v["op"].as_str() {
                    Some("serverInfo") => self.server_info = v,
                    Some("advertise") => {
                        for ch in v["channels"].as_array().unwrap() {
                            let enc = ch["schemaEncoding"].as_str().unwrap_or("").to_string();
                            let text = ch["schema"].as_str().unwrap_or("");
                            let schema = if matches!(enc.as_str(), "protobuf" | "flatbuffer") {
                                base64::engine::general_purpose::STANDARD
                                    .decode(text)
                                    .expect("a binary schema is base64")
                            } else {
                                text.as_bytes().to_vec()
                            };
                            self.channels.push(Advertised {
                                id: ch["id"].as_u64().unwrap(),
                                topic: ch["topic"].as_str().unwrap().into(),
                                encoding: ch["encoding"].as_str().unwrap().into(),
                                schema_name: ch["schemaName"].as_str().unwrap_or("").into(),
                                schema_encoding: enc,
                                schema,
                            });
                        }
                    }
                    _ => {}
                }
                true
            }
            Ok(Message::Binary(b)) => {
                assert_eq!(b[0], 0x01, "a Message Data frame");
                data(Data {
                    subscription: u32::from_le_bytes(b[1..5].try_into().unwrap()),
                    log_time_ns: u64::from_le_bytes(b[5..13].try_into().unwrap()),
                    payload: b[13..].to_vec(),
                });
                true
            }
            Ok(_) => true,
            Err(tungstenite::Error::Io(e))
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                false
            }
            Err(tungstenite::Error::ConnectionClosed | tungstenite::Error::AlreadyClosed) => {
                self.closed = true;
                false
            }
            Err(e) => panic!("the connection: {e}"),
        }
    }

    /// The channel advertised for `topic`.
    pub fn channel(&self, topic: &str) -> &Advertised {
        self.channels
            .iter()
            .find(|c| c.topic == topic)
            .unwrap_or_else(|| panic!("{topic} is not advertised"))
    }

    /// Subscribe to `topics`; subscription k is the k-th topic.
    pub fn subscribe(&mut self, topics: &[&str]) {
        let subs: Vec<_> = topics
            .iter()
            .enumerate()
            .map(|(k, t)| serde_json::json!({"id": k, "channelId": self.channel(t).id}))
            .collect();
        let msg = serde_json::json!({"op": "subscribe", "subscriptions": subs});
        self.ws.send(Message::Text(msg.to_string().into())).unwrap();
    }
}
