//! A Foxglove WebSocket client for the live server's benches (benches/foxglove_live.sh): the
//! tests' client (tests/common/ws.rs, written from Foxglove's published protocol) subscribed to
//! every channel the daemon advertises, reading for `--seconds` and counting the messages by
//! topic, or, with `--stall`, subscribing and then never reading again (a laptop whose Wi-Fi
//! went away, a frozen tab).
//!   cargo run --release --example foxglove_client -- PORT [--seconds S] [--stall]

#[path = "../tests/common/ws.rs"]
mod ws;

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let port: u16 = args
        .first()
        .and_then(|p| p.parse().ok())
        .expect("usage: foxglove_client PORT [--seconds S] [--stall]");
    let seconds: f64 = args
        .iter()
        .position(|a| a == "--seconds")
        .and_then(|k| args.get(k + 1))
        .and_then(|s| s.parse().ok())
        .unwrap_or(10.0);
    let stall = args.iter().any(|a| a == "--stall");
    let mut c = ws::Client::connect(
        port,
        endobridge::session::channels::COUNT,
        Duration::from_secs(30),
    );
    let topics: Vec<String> = c.channels.iter().map(|ch| ch.topic.clone()).collect();
    let refs: Vec<&str> = topics.iter().map(|t| t.as_str()).collect();
    c.subscribe(&refs);
    println!("subscribed to {} channels", topics.len());
    let t = Instant::now();
    if stall {
        // never read again: the server's queue for this client fills and drops
        std::thread::sleep(Duration::from_secs_f64(seconds));
        println!("stalled for {seconds} s");
        return;
    }
    let mut n: BTreeMap<String, u64> = BTreeMap::new();
    let mut bytes = 0u64;
    while t.elapsed().as_secs_f64() < seconds {
        c.next(|d| {
            bytes += d.payload.len() as u64;
            *n.entry(refs[d.subscription as usize].to_string())
                .or_default() += 1;
        });
    }
    let total: u64 = n.values().sum();
    println!(
        "received {total} messages, {:.1} MB, in {seconds} s",
        bytes as f64 / 1e6
    );
    for (topic, k) in n {
        println!("  {topic}: {k}");
    }
}
