#!/usr/bin/env python3
"""Golden vectors for the endobridge rig protocol, written from SPEC.md alone.

This is a second implementation of the spec, deliberately independent of the Rust codec and
the C reference: its own bitwise CRC-32C and its own COBS. It writes vectors.json: for each
case the wire bytes (hex) and what a receiver must make of them, one result per delimiter
that ends a non-empty frame. Run it from anywhere: python3 make_vectors.py > vectors.json
"""
import json
import struct


def crc32c(data: bytes) -> int:
    crc = 0xFFFFFFFF
    for b in data:
        crc ^= b
        for _ in range(8):
            crc = (crc >> 1) ^ 0x82F63B78 if crc & 1 else crc >> 1
    return crc ^ 0xFFFFFFFF


assert crc32c(b"123456789") == 0xE3069283


def cobs(data: bytes) -> bytes:
    out = bytearray([0])
    code_at, code = 0, 1
    for b in data:
        if b == 0:
            out[code_at] = code
            code_at, code = len(out), 1
            out.append(0)
        else:
            out.append(b)
            code += 1
            if code == 0xFF:
                out[code_at] = code
                code_at, code = len(out), 1
                out.append(0)
    out[code_at] = code
    return bytes(out)


def body(msg_id, payload, seq=0, time_us=0, major=1, minor=0, flags=0, declared_len=None):
    n = len(payload) if declared_len is None else declared_len
    h = struct.pack("<BBBBHHQ", major, minor, msg_id, flags, seq, n, time_us)
    data = h + payload
    return data + struct.pack("<I", crc32c(data))


def wire(b):
    return cobs(b) + b"\x00"


def hello(device_id, fw, caps, rate):
    return struct.pack("<IIIHH", device_id, fw, caps, rate, 0)


def sample(ins, roll, ud, lr, buttons, status):
    return struct.pack("<iiiiHH", ins, roll, ud, lr, buttons, status)


def contact(seq, flags, depth, n, force):
    return struct.pack("<HBBihhhHI", seq, flags, 0, depth, n[0], n[1], n[2], 0, force)


vectors = []


def case(name, meaning, raw, results):
    vectors.append({"name": name, "meaning": meaning, "hex": raw.hex(), "results": results})


def ok(kind, seq, time_us, fields, minor=0):
    return {"ok": {"type": kind, "seq": seq, "time_us": time_us, "minor": minor, **fields}}


H = {"device_id": 0x00C0FFEE, "firmware_version": 0x00010203, "capabilities": 0b11001, "max_rate_hz": 4000}
case("hello", "Hello from device 0xC0FFEE, firmware 1.2.3, serial+FF+buttons, up to 4 kHz",
     wire(body(0x01, hello(*H.values()), seq=0, time_us=1_000)), [ok("Hello", 0, 1000, H)])
A = {"host_version": 0x00000100, "accepted_capabilities": 0b11001, "sample_rate_hz": 1000}
case("hello_ack", "HelloAck from host 0.1.0 asking for 1 kHz",
     wire(body(0x02, struct.pack("<IIHH", A["host_version"], A["accepted_capabilities"], A["sample_rate_hz"], 0), seq=0, time_us=5)),
     [ok("HelloAck", 0, 5, A)])
S = {"insertion_counts": 123456, "roll_counts": -4096, "knob_ud_counts": 700, "knob_lr_counts": -1, "buttons": 0b101, "status": 0b1000}
case("rig_sample", "RigSample: insertion 123456 counts, roll -4096, knobs 700 and -1, air+suction, homed",
     wire(body(0x10, sample(*S.values()), seq=7, time_us=123_456_789)), [ok("RigSample", 7, 123456789, S)])
C = {"answers_seq": 7, "flags": 1, "depth_um": 1500, "normal_q15": [0, -23170, 23170], "force_mn": 2500}
case("contact", "Contact answering seq 7: in contact, 1.5 mm deep, normal (0, -0.707, 0.707), 2.5 N",
     wire(body(0x20, contact(7, 1, 1500, C["normal_q15"], 2500), seq=3, time_us=42)), [ok("Contact", 3, 42, C)])
case("heartbeat", "Heartbeat, uptime 60 s", wire(body(0x30, struct.pack("<I", 60_000), seq=9, time_us=60_000_000)),
     [ok("Heartbeat", 9, 60000000, {"uptime_ms": 60000})])
case("time_ping", "TimePing at host t0 = 1 000 000 µs", wire(body(0x40, struct.pack("<Q", 1_000_000), seq=1, time_us=1_000_000)),
     [ok("TimePing", 1, 1000000, {"host_t0_us": 1000000})])
case("time_pong", "TimePong: t0 1 000 000, device rx 5 000 100, tx 5 000 120",
     wire(body(0x41, struct.pack("<QQQ", 1_000_000, 5_000_100, 5_000_120), seq=2, time_us=5_000_120)),
     [ok("TimePong", 2, 5000120, {"host_t0_us": 1000000, "device_rx_us": 5000100, "device_tx_us": 5000120})])
text = b"encoder 2 fault"
case("error", "Error code 0xFFFF 'encoder 2 fault'",
     wire(body(0x7F, struct.pack("<HBB", 0xFFFF, len(text), 0) + text, seq=4, time_us=8)),
     [ok("Error", 4, 8, {"code": 0xFFFF, "text": text.decode()})])

good = body(0x10, sample(*S.values()), seq=7, time_us=123_456_789)
bad = bytearray(good)
bad[20] ^= 0x01
case("bad_crc", "RigSample with one payload bit flipped: CRC mismatch", wire(bytes(bad)), [{"error": "crc"}])
bad = bytearray(good)
bad[-1] ^= 0x80
case("bad_crc_in_crc", "RigSample with a bit of the CRC itself flipped", wire(bytes(bad)), [{"error": "crc"}])

# COBS runs: a valid frame never holds 254 non-zero bytes in a row (the high byte of `len`
# is 0), but a receiver meets such runs in noise and must decode them exactly. These bodies
# are 254 and 255 bytes without a zero, ending in a correct CRC-32C: the CRC only matches if
# COBS's 0xFF block was decoded byte-exact; the header then declares an impossible length.
def nonzero_body(total):
    for salt in range(1, 256):
        data = bytes([1, 0, 0x10, 1]) + bytes(((i * 7 + salt) % 255) + 1 for i in range(total - 8))
        data = bytes([1, 1, 0x10, 1]) + data[4:]
        b = data + struct.pack("<I", crc32c(data))
        if 0 not in b and len(b) == total:
            return b
    raise SystemExit("no salt gives a zero-free body")


for n in (254, 255):
    b = nonzero_body(n)
    w = wire(b)
    case(f"cobs_run_{n}", f"a {n}-byte body without a zero byte and with a correct CRC: COBS "
         f"{'fills one 254-byte block exactly' if n == 254 else 'needs a second block'} (wire {len(w)} bytes); "
         "the header's length field is then impossible",
         w, [{"error": "length"}])

short = sample(*S.values())[:12]
case("truncated_payload", "RigSample of an older minor with only 12 payload bytes: knobs missing read as 0",
     wire(body(0x10, short, seq=8, time_us=1)),
     [ok("RigSample", 8, 1, {**S, "knob_lr_counts": 0, "buttons": 0, "status": 0})])
longer = sample(*S.values()) + bytes([0xAB, 0xCD, 0xEF, 0x01])
case("extended_payload", "RigSample of minor 3 with 4 appended bytes: accepted, extra ignored",
     wire(body(0x10, longer, seq=9, time_us=2, minor=3)), [ok("RigSample", 9, 2, S, minor=3)])
case("sequence_wrap", "two heartbeats with seq 65535 then 0 (wrap, no gap)",
     wire(body(0x30, struct.pack("<I", 1), seq=65535, time_us=1)) + wire(body(0x30, struct.pack("<I", 2), seq=0, time_us=2)),
     [ok("Heartbeat", 65535, 1, {"uptime_ms": 1}), ok("Heartbeat", 0, 2, {"uptime_ms": 2})])
case("unknown_id", "a frame with id 0x55, unknown in 1.0: discarded and counted",
     wire(body(0x55, b"\x01\x02\x03", seq=5, time_us=3)), [{"error": "unknown", "id": 0x55, "seq": 5}])
case("major_2", "a frame of protocol 2.0: refused with a version error",
     wire(body(0x10, sample(*S.values()), major=2, minor=0, seq=1, time_us=1)), [{"error": "version", "major": 2, "minor": 0}])
case("length_mismatch", "header says 30 payload bytes, the frame has 20",
     wire(body(0x10, sample(*S.values()), declared_len=30, seq=1, time_us=1)), [{"error": "length"}])
case("too_short", "a 10-byte body: shorter than a header and CRC", wire(bytes(range(1, 11))), [{"error": "truncated"}])
case("error_text_too_long", "Error whose text_len (100) exceeds 64",
     wire(body(0x7F, struct.pack("<HBB", 3, 100, 0) + b"x" * 100, seq=1, time_us=1)), [{"error": "bad_payload"}])
garbage = bytes([0x13, 0x37, 0xFF, 0x42, 0x99])
case("garbage_between_frames", "a heartbeat, 5 bytes of line noise ending in a delimiter, idle 0x00 fill, a heartbeat",
     wire(body(0x30, struct.pack("<I", 10), seq=1, time_us=1)) + garbage + b"\x00\x00\x00" + wire(body(0x30, struct.pack("<I", 11), seq=2, time_us=2)),
     [ok("Heartbeat", 1, 1, {"uptime_ms": 10}), {"error": "cobs_or_crc"}, ok("Heartbeat", 2, 2, {"uptime_ms": 11})])

print(json.dumps({"spec": "endobridge rig protocol 1.0", "crc32c_check": "e3069283", "vectors": vectors}, indent=1))
