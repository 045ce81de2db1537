#!/usr/bin/env python3
"""Golden vectors for the endobridge rig protocol 1.1, written from SPEC.md alone.

This is a second implementation of the spec, deliberately independent of the Rust codec and
the C reference: its own bitwise CRC-32C, its own COBS (Cheshire & Baker: no 0x01 code byte
after a final 0xFF block), and the authenticated mode (§9) from the standard library's hmac
and hashlib. It writes vectors.json with these sections:

  vectors    wire bytes (hex) and what a receiver must make of them, one result per delimiter
             that ends a non-empty frame (SPEC.md §5); an entry with "receiver" is decoded by
             a receiver with that key, side and nonces (authenticated mode), one without by a
             receiver without a key
  bodies     frame bodies without COBS, as CAN and HID carry them (§6, §7)
  cobs       raw bytes and their COBS encoding (exact), with other encodings a decoder must
             also accept
  sequence   (previous, received) sequence numbers and how the receiver classifies them (§3.1)
  time_sync  a TimePing / TimePong exchange with the host's receive time, offset and round
             trip (§4.6)
  link       streams a host receives and what it must count and answer: which frames are
             sequence gaps (§3.1), which samples are answered, and what the unsolicited
             Contact of a stale link answers (§4.4)

Run it from anywhere: python3 make_vectors.py > vectors.json
"""
import hashlib
import hmac
import json
import struct

MINOR = 1  # the minor this script writes, and the receiver's


def crc32c(data: bytes) -> int:
    crc = 0xFFFFFFFF
    for b in data:
        crc ^= b
        for _ in range(8):
            crc = (crc >> 1) ^ 0x82F63B78 if crc & 1 else crc >> 1
    return crc ^ 0xFFFFFFFF


assert crc32c(b"123456789") == 0xE3069283


def cobs(data: bytes) -> bytes:
    """COBS as Cheshire & Baker describe it: blocks of up to 254 non-zero bytes; a block that
    is not 254 long stands for its bytes and a zero; the implicit zero after the last block is
    dropped, and a final 0xFF block is not followed by an empty 0x01 block."""
    out = bytearray()
    i = 0
    while True:
        block = bytearray()
        while i < len(data) and data[i] != 0 and len(block) < 254:
            block.append(data[i])
            i += 1
        if len(block) == 254:
            out.append(0xFF)
            out += block
            if i == len(data):
                return bytes(out)  # the data ends on a full block: nothing follows
            continue  # a 0xFF block stands for no zero: the next block starts here
        out.append(len(block) + 1)
        out += block
        if i == len(data):
            return bytes(out)  # the implicit trailing zero is dropped
        i += 1  # skip the zero this block stands for


def uncobs(enc: bytes) -> bytes:
    out = bytearray()
    i = 0
    while i < len(enc):
        code = enc[i]
        if code == 0 or i + code > len(enc):
            raise ValueError("bad COBS")
        out += enc[i + 1:i + code]
        if 0 in enc[i + 1:i + code]:
            raise ValueError("bad COBS")
        i += code
        if code != 0xFF and i < len(enc):
            out.append(0)
    return bytes(out)


def body(msg_id, payload, seq=0, time_us=0, major=1, minor=MINOR, flags=0, declared_len=None):
    n = len(payload) if declared_len is None else declared_len
    h = struct.pack("<BBBBHHQ", major, minor, msg_id, flags, seq, n, time_us)
    data = h + payload
    return data + struct.pack("<I", crc32c(data))


def wire(b):
    return cobs(b) + b"\x00"


def hello(device_id, fw, caps, rate, hello_nonce=0, v1_0=False):
    p = struct.pack("<IIIHH", device_id, fw, caps, rate, 0)
    return p if v1_0 else p + struct.pack("<Q", hello_nonce)


def hello_ack(host_version, caps, rate, stale_after_ms, session_nonce=0, v1_0=False):
    p = struct.pack("<IIHH", host_version, caps, rate, stale_after_ms)
    return p if v1_0 else p + struct.pack("<Q", session_nonce)


# authenticated mode (§9)
SIGNED, FROM_HOST = 0x01, 0x02


def signed_body(key, nonce, msg_id, payload, from_host, seq=0, time_us=0, minor=MINOR, declared_len=None):
    b = body(msg_id, payload, seq=seq, time_us=time_us, minor=minor,
             flags=SIGNED | (FROM_HOST if from_host else 0), declared_len=declared_len)
    return b + hmac.new(key, struct.pack("<Q", nonce) + b, hashlib.sha256).digest()[:16]


def sample(ins, roll, ud, lr, buttons, status):
    return struct.pack("<iiiiHH", ins, roll, ud, lr, buttons, status)


def contact(seq, flags, depth, n, force):
    return struct.pack("<HBBihhhHI", seq, flags, 0, depth, n[0], n[1], n[2], 0, force)


vectors = []


def case(name, meaning, raw, results, receiver=None):
    v = {"name": name, "meaning": meaning, "hex": raw.hex(), "results": results}
    if receiver is not None:
        v["receiver"] = receiver
    vectors.append(v)


def ok(kind, seq, time_us, fields, minor=MINOR, flags=0):
    return {"ok": {"type": kind, "seq": seq, "time_us": time_us, "minor": minor, "flags": flags, **fields}}


H = {"device_id": 0x00C0FFEE, "firmware_version": 0x00010203, "capabilities": 0b11001, "max_rate_hz": 4000, "hello_nonce": 0}
case("hello", "Hello from device 0xC0FFEE, firmware 1.2.3, serial+FF+buttons, up to 4 kHz (1.1: 24 bytes, "
     "hello_nonce 0 on an unsigned link)",
     wire(body(0x01, hello(*H.values()), seq=0, time_us=1_000)), [ok("Hello", 0, 1000, H)])
case("hello_1_0", "the same Hello from a 1.0 device: 16 bytes, hello_nonce read as 0",
     wire(body(0x01, hello(*H.values(), v1_0=True), seq=0, time_us=1_000, minor=0)), [ok("Hello", 0, 1000, H, minor=0)])
A = {"host_version": 0x00000100, "accepted_capabilities": 0b11001, "sample_rate_hz": 1000, "stale_after_ms": 50, "session_nonce": 0}
case("hello_ack", "HelloAck from host software 0.1.0 asking for 1 kHz, stale after 50 ms (1.1: 20 bytes, "
     "session_nonce 0 on an unsigned link)",
     wire(body(0x02, hello_ack(*A.values()), seq=0, time_us=5)), [ok("HelloAck", 0, 5, A)])
A0 = {**A, "stale_after_ms": 0}
case("hello_ack_1_0", "HelloAck from a 1.0 host: 12 bytes, the reserved u16 is 0, read as stale_after_ms 0 "
     "(not stated: the device assumes 50 ms)",
     wire(body(0x02, hello_ack(*A0.values(), v1_0=True), seq=0, time_us=5, minor=0)), [ok("HelloAck", 0, 5, A0, minor=0)])
case("hello_request", "HelloRequest (1.1): empty payload, the device answers with a Hello",
     wire(body(0x03, b"", seq=12, time_us=250_000)), [ok("HelloRequest", 12, 250000, {})])
S = {"insertion_counts": 123456, "roll_counts": -4096, "knob_ud_counts": 700, "knob_lr_counts": -1, "buttons": 0b101, "status": 0b1000}
case("rig_sample", "RigSample: insertion 123456 counts, roll -4096, knobs 700 and -1, air+suction, homed",
     wire(body(0x10, sample(*S.values()), seq=7, time_us=123_456_789)), [ok("RigSample", 7, 123456789, S)])
C = {"answers_seq": 7, "flags": 1, "depth_um": 1500, "normal_q15": [0, -23170, 23170], "force_mn": 2500}
case("contact", "Contact answering seq 7: in contact, 1.5 mm deep, normal (0, -0.707, 0.707), 2.5 N",
     wire(body(0x20, contact(7, 1, 1500, C["normal_q15"], 2500), seq=3, time_us=42)), [ok("Contact", 3, 42, C)])
CS = {**C, "flags": 0b11, "force_mn": 0}
case("contact_stale", "the unsolicited Contact sent the moment the link turns stale: the last answered "
     "sample's seq, depth, normal and in-contact bit, force 0 and force inhibited",
     wire(body(0x20, contact(7, 0b11, 1500, C["normal_q15"], 0), seq=4, time_us=50_042)), [ok("Contact", 4, 50042, CS)])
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
text = b"unknown message id 0x55"
case("error_unknown_message", "Error code 2 (informational, at most once per second) naming id 0x55",
     wire(body(0x7F, struct.pack("<HBB", 2, len(text), 0) + text, seq=5, time_us=9)),
     [ok("Error", 5, 9, {"code": 2, "text": text.decode()})])

good = body(0x10, sample(*S.values()), seq=7, time_us=123_456_789)
bad = bytearray(good)
bad[20] ^= 0x01
case("bad_crc", "RigSample with one payload bit flipped: CRC mismatch", wire(bytes(bad)), [{"error": "crc"}])
bad = bytearray(good)
bad[-1] ^= 0x80
case("bad_crc_in_crc", "RigSample with a bit of the CRC itself flipped", wire(bytes(bad)), [{"error": "crc"}])


# COBS runs: a valid frame never holds 254 non-zero bytes in a row (the high byte of `len`
# is 0), but a receiver meets such runs in noise and must decode them exactly. These bodies
# have no zero byte and end in a correct CRC-32C: the CRC only matches if COBS's 0xFF block
# was decoded byte-exact; the header then declares an impossible length.
def nonzero_body(total):
    for salt in range(1, 256):
        data = bytes([1, 1, 0x10, 0x80]) + bytes(((i * 7 + salt) % 255) + 1 for i in range(total - 8))
        b = data + struct.pack("<I", crc32c(data))
        if 0 not in b and len(b) == total:
            return b
    raise SystemExit("no salt gives a zero-free body")


for n in (254, 255):
    b = nonzero_body(n)
    w = wire(b)
    case(f"cobs_run_{n}", f"a {n}-byte body without a zero byte and with a correct CRC: COBS "
         f"{'fills one 0xFF block exactly, and nothing follows it' if n == 254 else 'needs a second block'} "
         f"(wire {len(w)} bytes); the header's length field is then impossible",
         w, [{"error": "length"}])
b254 = nonzero_body(254)
assert cobs(b254)[0] == 0xFF and len(cobs(b254)) == 255
case("cobs_run_254_extra_01", "the same 254-byte body as cobs_run_254 encoded with an empty 0x01 block after "
     "the final 0xFF block, as some COBS encoders (and the 1.0 C reference) write it: a decoder MUST accept it "
     "and read the same body", cobs(b254) + b"\x01\x00", [{"error": "length"}])
assert uncobs(cobs(b254) + b"\x01") == b254

# the framing limits (§2): at most 262 COBS bytes between delimiters; len <= 240 on its own
short = sample(*S.values())[:12]
big = sample(*S.values()) + bytes((i % 251) + 1 for i in range(220))
case("max_valid_frame", "the longest valid frame: a RigSample of minor 2 with 220 appended bytes, len 240, "
     "body 260 bytes, 261 COBS bytes, 262 on the wire",
     wire(body(0x10, big, seq=10, time_us=3, minor=2)), [ok("RigSample", 10, 3, S, minor=2)])
assert len(wire(body(0x10, big, minor=2))) == 262
b262 = nonzero_body(260)
assert len(cobs(b262)) == 262
case("cobs_262_bytes", "262 COBS bytes between delimiters (a 260-byte body without a zero): within the "
     "limit, so it is decoded; its header then declares an impossible length",
     wire(b262), [{"error": "length"}])
for n in (241, 242):
    payload = sample(*S.values()) + bytes(n - 20)
    w = wire(body(0x10, payload, seq=11, time_us=4))
    if n == 241:
        case("len_241", "a RigSample with len 241 and a valid CRC (262 COBS bytes): refused for its length "
             "alone, len is at most 240", w, [{"error": "length"}])
    else:
        case("len_242", "a RigSample with len 242 and a valid CRC: its 263 COBS bytes are over the framing "
             "limit, so it is discarded as overlong before its length is read (see bodies/len_242)",
             w, [{"error": "overlong"}])
    assert len(w) - 1 == (262 if n == 241 else 263)
hb = wire(body(0x30, struct.pack("<I", 12), seq=3, time_us=3))
case("overlong_263", "263 non-zero bytes before a delimiter: discarded as overlong; the heartbeat after "
     "it decodes (the receiver resynchronised)", bytes([0x42]) * 263 + b"\x00" + hb,
     [{"error": "overlong"}, ok("Heartbeat", 3, 3, {"uptime_ms": 12})])
case("overlong_then_idle", "1000 bytes of noise without a delimiter, then idle fill, then a heartbeat",
     bytes(((i * 13) % 255) + 1 for i in range(1000)) + b"\x00\x00" + hb,
     [{"error": "overlong"}, ok("Heartbeat", 3, 3, {"uptime_ms": 12})])

case("truncated_payload", "RigSample of an older minor with only 12 payload bytes: knobs missing read as 0",
     wire(body(0x10, short, seq=8, time_us=1, minor=0)),
     [ok("RigSample", 8, 1, {**S, "knob_lr_counts": 0, "buttons": 0, "status": 0}, minor=0)])
longer = sample(*S.values()) + bytes([0xAB, 0xCD, 0xEF, 0x01])
case("extended_payload", "RigSample of minor 3 with 4 appended bytes: accepted, extra ignored",
     wire(body(0x10, longer, seq=9, time_us=2, minor=3)), [ok("RigSample", 9, 2, S, minor=3)])
case("rig_sample_1_0", "a RigSample from a 1.0 device: the same layout, minor 0",
     wire(body(0x10, sample(*S.values()), seq=7, time_us=123_456_789, minor=0)), [ok("RigSample", 7, 123456789, S, minor=0)])
case("sequence_wrap", "two heartbeats with seq 65535 then 0 (wrap, no gap)",
     wire(body(0x30, struct.pack("<I", 1), seq=65535, time_us=1)) + wire(body(0x30, struct.pack("<I", 2), seq=0, time_us=2)),
     [ok("Heartbeat", 65535, 1, {"uptime_ms": 1}), ok("Heartbeat", 0, 2, {"uptime_ms": 2})])
case("unknown_id", "a frame with id 0x55, unknown in 1.1: discarded and counted",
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

# authenticated mode (§9): one key, one session; every frame below is signed unless said
KEY = bytes(((i * 37) + 11) % 256 for i in range(32))
SESSION = 0x8A3F21C4D5E6F708
HELLO_NONCE = 0x1122334455667788
assert len(KEY) == 32


def recv(side, session=SESSION, hello_nonce=HELLO_NONCE, key=KEY):
    return {"key": key.hex(), "side": side, "session_nonce": session, "hello_nonce": hello_nonce}


SF = SIGNED  # flags of what a device signs
SFH = SIGNED | FROM_HOST  # flags of what the host signs
HS = {**H, "hello_nonce": HELLO_NONCE}
sh = signed_body(KEY, 0, 0x01, hello(*HS.values()), False, seq=0, time_us=1_000)
case("signed_hello", "a signed Hello (nonce 0) carrying the device's hello_nonce, to a host with the key and no "
     "session yet", wire(sh), [ok("Hello", 0, 1000, HS, flags=SF)], receiver=recv("host", session=None, hello_nonce=0))
case("signed_hello_twice", "the same signed Hello twice: handshake frames are not time-checked, both are accepted "
     "(a replayed Hello can only start a handshake)", wire(sh) + wire(sh),
     [ok("Hello", 0, 1000, HS, flags=SF)] * 2, receiver=recv("host", session=None, hello_nonce=0))
case("signed_hello_request", "a signed HelloRequest (nonce 0, FROM_HOST) to a device, whatever its session",
     wire(signed_body(KEY, 0, 0x03, b"", True, seq=40, time_us=900)), [ok("HelloRequest", 40, 900, {}, flags=SFH)],
     receiver=recv("device"))
AS = {**A, "session_nonce": SESSION}
case("signed_hello_ack", "the HelloAck answering it: session_nonce in the payload, signed with the Hello's "
     "hello_nonce, to the device that sent that Hello (no session yet)",
     wire(signed_body(KEY, HELLO_NONCE, 0x02, hello_ack(*AS.values()), True, seq=0, time_us=5)),
     [ok("HelloAck", 0, 5, AS, flags=SFH)], receiver=recv("device", session=None))
case("signed_hello_ack_stale", "a HelloAck signed with an earlier hello_nonce (recorded from an earlier handshake "
     "and replayed): refused", wire(signed_body(KEY, HELLO_NONCE - 1, 0x02, hello_ack(*AS.values()), True, seq=0, time_us=5)),
     [{"error": "auth"}], receiver=recv("device", session=None))
ss = signed_body(KEY, SESSION, 0x10, sample(*S.values()), False, seq=7, time_us=123_456_789)
case("signed_rig_sample", "a signed RigSample (session nonce) to the host of that session",
     wire(ss), [ok("RigSample", 7, 123456789, S, flags=SF)], receiver=recv("host"))
CSg = {**C}
sc = signed_body(KEY, SESSION, 0x20, contact(7, 1, 1500, C["normal_q15"], 2500), True, seq=3, time_us=42)
case("signed_contact", "a signed Contact (session nonce, FROM_HOST) to the device of that session",
     wire(sc), [ok("Contact", 3, 42, CSg, flags=SFH)], receiver=recv("device"))
case("signed_replay", "the same signed RigSample twice: the second is a replay (time_us not after the last)",
     wire(ss) + wire(ss), [ok("RigSample", 7, 123456789, S, flags=SF), {"error": "replay"}], receiver=recv("host"))
s2 = signed_body(KEY, SESSION, 0x10, sample(*S.values()), False, seq=8, time_us=123_457_789)
s_old = signed_body(KEY, SESSION, 0x10, sample(*S.values()), False, seq=9, time_us=123_457_000)
case("signed_time_goes_back", "three signed RigSamples; the third's time_us is before the second's: refused",
     wire(ss) + wire(s2) + wire(s_old),
     [ok("RigSample", 7, 123456789, S, flags=SF), ok("RigSample", 8, 123457789, S, flags=SF), {"error": "replay"}],
     receiver=recv("host"))
case("signed_other_nonce", "a RigSample signed with another session's nonce (recorded earlier): refused",
     wire(signed_body(KEY, SESSION ^ 1, 0x10, sample(*S.values()), False, seq=7, time_us=123_456_789)),
     [{"error": "auth"}], receiver=recv("host"))
case("signed_other_key", "a RigSample signed with another key: refused",
     wire(signed_body(bytes(32), SESSION, 0x10, sample(*S.values()), False, seq=7, time_us=123_456_789)),
     [{"error": "auth"}], receiver=recv("host"))
forged = bytearray(sc[:-20])
forged[16 + 16] ^= 0x40  # force_mn low byte: 2500 mN becomes 2436 mN
forged = bytes(forged) + struct.pack("<I", crc32c(bytes(forged))) + sc[-16:]
case("signed_forged_force", "the signed Contact with its force changed and the CRC recomputed, the tag kept: refused",
     wire(forged), [{"error": "auth"}], receiver=recv("device"))
flip = bytearray(sc)
flip[-3] ^= 0x08
case("signed_tag_flip", "the signed Contact with one bit of its tag flipped (the CRC does not cover the tag): refused",
     wire(bytes(flip)), [{"error": "auth"}], receiver=recv("device"))
flip = bytearray(sc)
flip[20] ^= 0x01
case("signed_payload_flip", "the signed Contact with one payload bit flipped: the CRC fails first",
     wire(bytes(flip)), [{"error": "crc"}], receiver=recv("device"))
case("signed_reflected", "a Heartbeat the host signed, sent back to the host (FROM_HOST set): refused",
     wire(signed_body(KEY, SESSION, 0x30, struct.pack("<I", 7), True, seq=1, time_us=200_000_000)),
     [{"error": "auth"}], receiver=recv("host"))
case("signed_before_session", "a signed RigSample to a host that has no session yet (no nonce to check it with): refused",
     wire(signed_body(KEY, 0, 0x10, sample(*S.values()), False, seq=7, time_us=1)),
     [{"error": "auth"}], receiver=recv("host", session=None, hello_nonce=0))
case("unsigned_on_keyed", "an unsigned RigSample to a host with a key: refused",
     wire(good), [{"error": "auth"}], receiver=recv("host"))
case("signed_on_keyless", "a signed RigSample to a host without a key: refused",
     wire(ss), [{"error": "auth_unexpected"}])
big_s = sample(*S.values()) + bytes((i % 251) + 1 for i in range(204))
case("signed_max_payload", "the longest signed frame: a RigSample of minor 2 with 224 payload bytes, body 260, "
     "262 bytes on the wire", wire(signed_body(KEY, SESSION, 0x10, big_s, False, seq=10, time_us=3, minor=2)),
     [ok("RigSample", 10, 3, S, minor=2, flags=SF)], receiver=recv("host"))
assert len(wire(signed_body(KEY, SESSION, 0x10, big_s, False, minor=2))) == 262
case("signed_len_225", "a signed RigSample with len 225, valid CRC and tag: over the 224 a signed frame may carry",
     wire(signed_body(KEY, SESSION, 0x10, sample(*S.values()) + bytes(205), False, seq=11, time_us=4)),
     [{"error": "length"}], receiver=recv("host"))
case("signed_truncated", "a body that says SIGNED but is too short to hold a tag after header and CRC",
     wire(body(0x30, struct.pack("<I", 1), flags=SIGNED)), [{"error": "truncated"}], receiver=recv("host"))

# bodies as CAN and HID carry them (no COBS, no delimiter): decode_body's verdict
bodies = []


def body_case(name, meaning, b, result):
    bodies.append({"name": name, "meaning": meaning, "hex": b.hex(), "result": result})


body_case("rig_sample", "the RigSample of vectors/rig_sample as a body", good, ok("RigSample", 7, 123456789, S))
for n in (241, 242):
    body_case(f"len_{n}", f"a RigSample body with len {n} and a valid CRC: refused for its length, len is at most 240",
              body(0x10, sample(*S.values()) + bytes(n - 20), seq=11, time_us=4), {"error": "length"})
body_case("bad_crc", "the RigSample body with a payload bit flipped", bytes(bad), {"error": "crc"})
body_case("signed_on_keyless", "a signed RigSample body to a receiver without a key (bodies are decoded keyless)",
          ss, {"error": "auth_unexpected"})

# COBS alone: raw bytes, their one encoding, and encodings a decoder must also accept
cobs_cases = []


def cobs_case(name, raw, also=()):
    enc = cobs(raw)
    assert uncobs(enc) == raw
    for a in also:
        assert uncobs(a) == raw
    cobs_cases.append({"name": name, "raw": raw.hex(), "encoded": enc.hex(), "also_decodes": [a.hex() for a in also]})


run = lambda n, start=1: bytes(((i + start - 1) % 255) + 1 for i in range(n))  # noqa: E731
cobs_case("one_zero", b"\x00")
cobs_case("zero_inside", b"\x11\x22\x00\x33")
cobs_case("two_zeros_at_end", b"\x11\x00\x00")
cobs_case("run_253", run(253))
cobs_case("run_254", run(254), also=[cobs(run(254)) + b"\x01"])
cobs_case("run_255", run(255))
cobs_case("run_254_then_zero", run(254) + b"\x00")
cobs_case("zero_then_run_254", b"\x00" + run(254))
cobs_case("run_508", run(508), also=[cobs(run(508)) + b"\x01"])
assert cobs(run(254)) == b"\xff" + run(254)
assert cobs(run(255)) == b"\xff" + run(254) + b"\x02" + run(255)[254:]
assert cobs(run(254) + b"\x00") == b"\xff" + run(254) + b"\x01\x01"


# sequence numbers (§3.1): d = (seq - prev) mod 65536
def classify(prev, seq):
    d = (seq - prev) % 65536
    if d == 0:
        return {"kind": "duplicate", "missing": 0}
    if d == 1:
        return {"kind": "in_order", "missing": 0}
    if d <= 32768:
        return {"kind": "gap", "missing": d - 1}
    return {"kind": "older", "missing": 0}


sequence = [{"prev": p, "seq": s, **classify(p, s)} for p, s in [
    (10, 11), (65535, 0), (65534, 1), (10, 10), (10, 9), (0, 32768), (0, 32769), (0, 65535), (40000, 7232),
    (40000, 7233), (5, 4)]]
assert sequence[5]["missing"] == 32767 and sequence[6]["kind"] == "older"


# TimePing / TimePong (§4.6): offset = ((t1 - t0) + (t2 - t3)) / 2 rounded toward zero,
# round trip = (t3 - t0) - (t2 - t1)
def div2_toward_zero(x):
    return -((-x) // 2) if x < 0 else x // 2


time_sync = []
for name, t0, t1, t2, t3, seqs in [
    ("device_ahead", 1_000_000, 5_000_100, 5_000_120, 1_000_250, (1, 2)),
    ("device_behind_odd", 10_000_000, 2_000_061, 2_000_070, 10_000_100, (2, 3)),
]:
    offset = div2_toward_zero((t1 - t0) + (t2 - t3))
    rtt = (t3 - t0) - (t2 - t1)
    time_sync.append({
        "name": name,
        "ping_hex": wire(body(0x40, struct.pack("<Q", t0), seq=seqs[0], time_us=t0)).hex(),
        "pong_hex": wire(body(0x41, struct.pack("<QQQ", t0, t1, t2), seq=seqs[1], time_us=t2)).hex(),
        "host_t3_us": t3, "offset_us": offset, "round_trip_us": rtt,
    })
assert time_sync[0]["offset_us"] == 3_999_985 and time_sync[0]["round_trip_us"] == 230
assert time_sync[1]["offset_us"] == -7_999_984 and time_sync[1]["round_trip_us"] == 91

# Host link behaviour (§3.1, §4.4, 1.1 revision 2): a stream the host receives, frame by
# frame, and what it must count and answer. A frame that passed steps 1-6 (an unknown id, a
# bad payload) moves the sequence on and is no gap; a frame discarded at steps 1-6 (a CRC) is
# one; the unsolicited zero-force Contact of a link gone stale answers the last RigSample
# answered, never a later Heartbeat.
HELLO_P = hello(0x00C0FFEE, 0x00010203, 0b11001, 4000)
SAMPLE_P = sample(1000, 0, 0, 0, 0, 0)
BAD_ERROR_P = struct.pack("<HBB", 0xFFFF, 100, 0) + b"x"  # text_len 100 > 64
link = []


def link_case(name, meaning, frames, expect):
    link.append({"name": name, "meaning": meaning,
                 "frames_hex": [wire(b).hex() for b in frames], "expect": expect})


link_case("unknown_ids_and_bad_payloads_are_no_gaps",
          "a Hello, then seq 1-9: samples at 1, 4, 7, an unknown id 0x55 at 2, 5, 8 and an Error "
          "with text_len 100 at 3, 6, 9; nothing lost",
          [body(0x01, HELLO_P, seq=0)] + [
              body(0x10, SAMPLE_P, seq=q, time_us=q * 1000) if q % 3 == 1 else
              body(0x55, b"\x01\x02", seq=q, time_us=q * 1000) if q % 3 == 2 else
              body(0x7F, BAD_ERROR_P, seq=q, time_us=q * 1000)
              for q in range(1, 10)],
          {"sequence_gaps": 0, "duplicates": 0, "unknown": 3, "bad_payload": 3, "answered": [1, 4, 7]})
damaged = bytearray(body(0x10, SAMPLE_P, seq=2, time_us=2000))
damaged[-1] ^= 0xFF
link_case("a_damaged_frame_is_a_gap",
          "a Hello, samples 1 and 3, and sample 2 with a wrong CRC between them",
          [body(0x01, HELLO_P, seq=0), body(0x10, SAMPLE_P, seq=1, time_us=1000), bytes(damaged),
           body(0x10, SAMPLE_P, seq=3, time_us=3000)],
          {"sequence_gaps": 1, "duplicates": 0, "unknown": 0, "bad_payload": 0, "answered": [1, 3]})
link_case("stale_contact_answers_the_last_sample",
          "a Hello, samples 1 and 2, a Heartbeat 3, then silence past stale_after_ms: the one "
          "unsolicited Contact answers 2 (force 0, force inhibited)",
          [body(0x01, HELLO_P, seq=0), body(0x10, SAMPLE_P, seq=1, time_us=1000),
           body(0x10, SAMPLE_P, seq=2, time_us=2000), body(0x30, struct.pack("<I", 3), seq=3, time_us=3000)],
          {"sequence_gaps": 0, "duplicates": 0, "unknown": 0, "bad_payload": 0, "answered": [1, 2],
           "stale_contact_answers_seq": 2})

# HMAC-SHA256 check values: RFC 4231 test case 2, and the tag of signed_rig_sample
assert hmac.new(b"Jefe", b"what do ya want for nothing?", hashlib.sha256).hexdigest() == \
    "5bdcc146bf60754e6a042426089575c75a003f089d2739839dec58b964ec3843"
auth = {"key": KEY.hex(), "session_nonce": SESSION, "hello_nonce": HELLO_NONCE,
        "sha256_abc": hashlib.sha256(b"abc").hexdigest(),
        "hmac_rfc4231_2": hmac.new(b"Jefe", b"what do ya want for nothing?", hashlib.sha256).hexdigest(),
        "signed_rig_sample_tag": ss[-16:].hex()}

print(json.dumps({"spec": "endobridge rig protocol 1.1", "crc32c_check": "e3069283", "vectors": vectors,
                  "auth": auth,
                  "bodies": bodies, "cobs": cobs_cases, "sequence": sequence, "time_sync": time_sync,
                  "link": link}, indent=1))
