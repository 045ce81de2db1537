#!/usr/bin/env python3
"""A rig device written from protocol/SPEC.md alone, played against the release binary.

Each check starts its own daemon (`endobridge rig` or `endobridge run`) on a fresh pty and
kills it at the end. Prints PASS/FAIL per item with evidence; exits 1 if any item fails.
Standard library only.
"""
import os
import pty  # noqa: F401  (os.openpty is used; pty kept for clarity)
import select
import signal
import struct
import subprocess
import sys
import tempfile
import time
import tty

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
# ENDOBRIDGE_BIN names another build (default: the release binary)
BIN = os.environ.get("ENDOBRIDGE_BIN", os.path.join(ROOT, "target", "release", "endobridge"))
WORK = tempfile.mkdtemp(prefix="spec_device_")

# ---------------------------------------------------------------- CRC-32C (SPEC §2)
_T = []
for _i in range(256):
    _c = _i
    for _ in range(8):
        _c = (_c >> 1) ^ 0x82F63B78 if _c & 1 else _c >> 1
    _T.append(_c)


def crc32c(data):
    c = 0xFFFFFFFF
    for b in data:
        c = _T[(c ^ b) & 0xFF] ^ (c >> 8)
    return c ^ 0xFFFFFFFF


assert crc32c(b"123456789") == 0xE3069283


# ---------------------------------------------------------------- COBS (SPEC §2)
def cobs_encode(data):
    """Cheshire & Baker COBS; no empty 0x01 block after a final 0xFF block (SPEC §2)."""
    out = bytearray([0])
    code_idx, code = 0, 1
    just_closed_full = False
    for b in data:
        just_closed_full = False
        if b == 0:
            out[code_idx] = code
            code_idx, code = len(out), 1
            out.append(0)
        else:
            out.append(b)
            code += 1
            if code == 0xFF:
                out[code_idx] = code
                code_idx, code = len(out), 1
                out.append(0)
                just_closed_full = True
    if just_closed_full:
        out.pop()          # the data ended with a full 254-byte run: nothing after its 0xFF block
    else:
        out[code_idx] = code
    return bytes(out)


def cobs_decode(data):
    out = bytearray()
    i = 0
    n = len(data)
    while i < n:
        code = data[i]
        if code == 0:
            raise ValueError("cobs: zero code")
        i += 1
        if i + code - 1 > n:
            raise ValueError("cobs: block overruns")
        out += data[i:i + code - 1]
        i += code - 1
        if code != 0xFF and i < n:
            out.append(0)
    return bytes(out)


assert cobs_encode(bytes(range(1, 255))) == b"\xff" + bytes(range(1, 255))
assert cobs_decode(cobs_encode(b"\x00\x01\x00")) == b"\x00\x01\x00"
assert cobs_encode(b"\x11\x22\x00\x33") == b"\x03\x11\x22\x02\x33"

# ---------------------------------------------------------------- messages (SPEC §3, §4)
HELLO, HELLOACK, HELLOREQ, SAMPLE, CONTACT, HEARTBEAT, PING, PONG, ERROR = (
    0x01, 0x02, 0x03, 0x10, 0x20, 0x30, 0x40, 0x41, 0x7F)
NAMES = {HELLO: "Hello", HELLOACK: "HelloAck", HELLOREQ: "HelloRequest", SAMPLE: "RigSample",
         CONTACT: "Contact", HEARTBEAT: "Heartbeat", PING: "TimePing", PONG: "TimePong",
         ERROR: "Error"}
T0 = time.monotonic()


def now_us():
    return int((time.monotonic() - T0) * 1e6) + 1_000_000


def body(mid, seq, payload, major=1, minor=1, flags=0, time_us=None, len_field=None):
    if time_us is None:
        time_us = now_us()
    if len_field is None:
        len_field = len(payload)
    hdr = struct.pack("<BBBBHHQ", major, minor, mid, flags, seq & 0xFFFF, len_field, time_us)
    b = hdr + payload
    return b + struct.pack("<I", crc32c(b))


def wire(*a, **k):
    return cobs_encode(body(*a, **k)) + b"\x00"


def hello_payload(max_rate=500, device_id=0x1234, fw=0x000101, caps=1):
    return struct.pack("<IIIHHQ", device_id, fw, caps, max_rate, 0, 0)


def sample_payload(ins=0, roll=0, ud=0, lr=0, buttons=0, status=0):
    return struct.pack("<iiiiHH", ins, roll, ud, lr, buttons, status)


class Frame:
    def __init__(self, raw, t):
        self.t = t
        self.raw = raw
        (self.major, self.minor, self.id, self.flags, self.seq, self.len,
         self.time_us) = struct.unpack_from("<BBBBHHQ", raw)
        self.payload = raw[16:-4]

    def contact(self):
        p = self.payload + bytes(20)
        ans, fl, _r, depth, nx, ny, nz, _r2, force = struct.unpack_from("<HBBihhhHI", p)
        return dict(answers_seq=ans, in_contact=bool(fl & 1), inhibited=bool(fl & 2),
                    flags=fl, depth_um=depth, normal=(nx, ny, nz), force_mn=force)

    def helloack(self):
        p = self.payload + bytes(20)
        hv, caps, rate, stale, nonce = struct.unpack_from("<IIHHQ", p)
        return dict(host_version="0x%06x" % hv, accepted_capabilities=caps,
                    sample_rate_hz=rate, stale_after_ms=stale, session_nonce=nonce)

    def error(self):
        code, tl, _r = struct.unpack_from("<HBB", self.payload)
        return code, self.payload[4:4 + tl].decode("utf-8", "replace")

    def __repr__(self):
        return "%s(v%d.%d seq=%d len=%d)" % (NAMES.get(self.id, hex(self.id)), self.major,
                                              self.minor, self.seq, self.len)


# ---------------------------------------------------------------- the device
class Device:
    def __init__(self, mode="rig", seconds=None, config=None, env=None):
        self.master, slave = os.openpty()
        tty.setraw(slave)
        self.path = os.ttyname(slave)
        os.set_blocking(self.master, False)
        os.set_inheritable(slave, False)
        self.out = open(os.path.join(WORK, "stdout_%d.txt" % id(self)), "w+")
        self.err = open(os.path.join(WORK, "stderr_%d.txt" % id(self)), "w+")
        if mode == "rig":
            cmd = [BIN, "rig", "--serial", self.path]
        else:
            cmd = [BIN, "run", "--config", config, "--device", self.path]
        if seconds:
            cmd += ["--seconds", str(seconds)]
        self.cmd, self.env = cmd, env
        self.proc = subprocess.Popen(cmd, stdout=self.out, stderr=self.err,
                                     stdin=subprocess.DEVNULL, close_fds=True, env=env)
        # keep the slave open until the daemon has opened it (avoids EIO/hangup on the master)
        self._slave = slave
        self.buf = bytearray()
        self.frames = []       # all frames received, in order
        self.bad = []          # undecodable host frames
        self.seq = 0
        self.sent_samples = {}  # seq -> time sent
        self.auto_pong = True
        self.pongs = 0
        self.auto_hello_on_request = False
        self.sample_rate = 500
        self.stale_ms = 50
        self.last_hello = 0
        self.minor = 1            # a 1.0 device writes 0 here
        self.drop_when_full = False  # a UART does not wait for a listener

    def close_slave(self):
        if self._slave is not None:
            os.close(self._slave)
            self._slave = None

    def send(self, data):
        self.last_write = time.monotonic()
        view = memoryview(data)
        while view:
            try:
                n = os.write(self.master, view)
                view = view[n:]
            except BlockingIOError:
                if self.drop_when_full:
                    return
                select.select([], [self.master], [], 0.01)

    def send_frame(self, mid, payload, **k):
        k.setdefault("minor", self.minor)
        seq = k.pop("seq", None)
        if seq is None:
            self.seq = (self.seq + 1) & 0xFFFF
            seq = self.seq
        self.send(wire(mid, seq, payload, **k))
        return seq

    def hello(self, max_rate=500):
        self.last_hello = time.monotonic()
        return self.send_frame(HELLO, hello_payload(max_rate))

    def sample(self, seq=None, **k):
        s = self.send_frame(SAMPLE, sample_payload(**k), seq=seq)
        self.sent_samples.setdefault(s, time.monotonic())
        return s

    def poll(self, timeout=0.0):
        """Read what is there, decode frames, answer TimePings. Returns new frames."""
        new = []
        r, _, _ = select.select([self.master], [], [], timeout)
        if not r:
            return new
        while True:
            try:
                chunk = os.read(self.master, 65536)
            except (BlockingIOError, OSError):
                break
            if not chunk:
                break
            self.buf += chunk
        t = time.monotonic()
        while True:
            i = self.buf.find(b"\x00")
            if i < 0:
                break
            enc = bytes(self.buf[:i])
            del self.buf[:i + 1]
            if not enc:
                continue
            try:
                raw = cobs_decode(enc)
            except ValueError as e:
                self.bad.append(("cobs", enc, str(e)))
                continue
            if len(raw) < 20 or crc32c(raw[:-4]) != struct.unpack("<I", raw[-4:])[0]:
                self.bad.append(("crc/trunc", enc, ""))
                continue
            f = Frame(raw, t)
            self.frames.append(f)
            new.append(f)
            if f.id == PING and self.auto_pong:
                (t0,) = struct.unpack_from("<Q", f.payload)
                rx = now_us()
                self.send_frame(PONG, struct.pack("<QQQ", t0, rx, now_us()))
                self.pongs += 1
            if f.id == HELLOREQ and self.auto_hello_on_request:
                self.hello()
        return new

    def run_for(self, seconds, rate=None, stream=True, **sample_kw):
        """Stream RigSamples at `rate` for `seconds`, polling as we go."""
        rate = rate or self.sample_rate
        period = 1.0 / rate
        end = time.monotonic() + seconds
        nxt = time.monotonic()
        while True:
            tnow = time.monotonic()
            if tnow >= end:
                break
            if stream and tnow >= nxt:
                self.sample(**sample_kw)
                nxt += period
                if nxt < tnow - 0.05:
                    nxt = tnow
            self.poll(max(0.0, min(nxt, end) - time.monotonic()) if stream else
                      max(0.0, min(end - time.monotonic(), 0.01)))
        self.poll(0)

    def wait_for(self, pred, timeout, stream=False, **kw):
        """Poll (optionally streaming samples) until a frame satisfies pred."""
        end = time.monotonic() + timeout
        period = 1.0 / self.sample_rate
        nxt = time.monotonic()
        while time.monotonic() < end:
            if stream and time.monotonic() >= nxt:
                self.sample(**kw)
                nxt += period
            for f in self.poll(0.001 if stream else 0.01):
                if pred(f):
                    return f
        return None

    def handshake(self, timeout=5.0, max_rate=500):
        """Hello at once, then every second until a HelloAck (SPEC §4.1, §8.1)."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if time.monotonic() - self.last_hello >= 1.0:
                self.hello(max_rate)
            f = self.wait_for(lambda f: f.id == HELLOACK, 0.1)
            if f:
                ack = f.helloack()
                self.sample_rate = ack["sample_rate_hz"] or self.sample_rate
                self.stale_ms = ack["stale_after_ms"] or 50
                return f
        return None

    def wait_open(self, timeout=10.0):
        """Wait until the daemon holds the pty (its stderr says so, or just a short delay)."""
        time.sleep(0.3)
        self.close_slave()

    def restart_daemon(self):
        """Stop the daemon (SIGTERM, as systemctl restart does) and start it again on the same
        pty, while this device goes on as it was."""
        self.proc.send_signal(signal.SIGTERM)
        end = time.monotonic() + 20
        while time.monotonic() < end and self.proc.poll() is None:
            self.poll(0.02)
        self.proc = subprocess.Popen(self.cmd, stdout=self.out, stderr=self.err,
                                     stdin=subprocess.DEVNULL, close_fds=True, env=self.env)

    def stop(self):
        self.close_slave()
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            # keep draining the master so the daemon's last writes do not block
            end = time.monotonic() + 5
            while time.monotonic() < end and self.proc.poll() is None:
                self.poll(0.02)
            if self.proc.poll() is None:
                self.proc.kill()
                self.proc.wait()
        try:
            self.poll(0.05)
        except Exception:
            pass
        os.close(self.master)
        self.out.seek(0)
        self.err.seek(0)
        self.stdout = self.out.read()
        self.stderr = self.err.read()
        self.out.close()
        self.err.close()
        return self.stdout, self.stderr

    def contacts(self):
        return [f for f in self.frames if f.id == CONTACT]


def tail(text, n=12):
    lines = [l for l in text.strip().splitlines() if l.strip()]
    return "\n      ".join(lines[-n:])


RESULTS = []


def report(name, ok, evidence):
    RESULTS.append((name, ok))
    print("%s %s" % ("PASS" if ok else "FAIL", name))
    for line in evidence:
        print("    " + line)
    sys.stdout.flush()


def item(fn):
    def wrapped():
        try:
            fn()
        except Exception as e:  # an item that crashes is a failure, not a crash of the suite
            import traceback
            report(fn.__name__, False, ["exception: %r" % e] + traceback.format_exc().splitlines())
    wrapped.__name__ = fn.__name__
    return wrapped


# ---------------------------------------------------------------- items
@item
def item1_handshake():
    d = Device("rig")
    d.wait_open()
    t = time.monotonic()
    f = d.handshake(max_rate=500)
    dt = (time.monotonic() - t) * 1000
    d.run_for(0.2)
    out, err = d.stop()
    ev = []
    ok = f is not None
    if f:
        ack = f.helloack()
        ev.append("HelloAck after %.1f ms: %r raw=%s" % (dt, f, f.raw.hex()))
        ev.append("fields: %r" % ack)
        checks = [
            ("header major == 1", f.major == 1),
            ("header minor == 1 (1.1 host)", f.minor == 1),
            ("len == 20 (1.1 layout)", f.len == 20),
            ("0 < sample_rate_hz <= max_rate_hz 500", 0 < ack["sample_rate_hz"] <= 500),
            ("stale_after_ms == 50 (README: rig stale after 50 ms)", ack["stale_after_ms"] == 50),
            ("accepted_capabilities subset of 0x1", ack["accepted_capabilities"] & ~1 == 0),
            ("session_nonce 0 (unsigned)", ack["session_nonce"] == 0),
            ("flags 0 (unsigned link)", f.flags == 0),
        ]
        for n, c in checks:
            ev.append("%s %s" % ("ok  " if c else "BAD ", n))
            ok = ok and c
    else:
        ev.append("no HelloAck within 5 s; frames: %r" % d.frames[:10])
    ev.append("rig stdout: " + tail(out, 6))
    report("1 handshake", ok, ev)


@item
def item2_samples_answered():
    d = Device("rig")
    d.wait_open()
    ack = d.handshake()
    first = d.seq + 1
    d.run_for(2.0, ins=1000)
    t_end = time.monotonic()
    d.run_for(0.1, stream=False)
    last = d.seq
    out, err = d.stop()
    sent = sorted(s for s in d.sent_samples if first <= s <= last)
    # Contacts of the streaming period (the unsolicited stale/close Contacts come later)
    in_period = [c for c in d.contacts() if c.t <= t_end + 0.02]
    late = [c.contact() for c in d.contacts() if c.t > t_end + 0.02]
    cs = [c.contact() for c in in_period]
    by = {}
    for c in cs:
        by.setdefault(c["answers_seq"], []).append(c)
    missing = [s for s in sent if s not in by]
    multi = [s for s in sent if len(by.get(s, [])) > 1]
    extra = sorted(set(by) - set(sent))
    not_inh = [c for c in cs if c["answers_seq"] in sent and (not c["inhibited"] or c["force_mn"])]
    lat = sorted((f.t - d.sent_samples[f.contact()["answers_seq"]]) * 1000 for f in d.contacts()
                 if f.contact()["answers_seq"] in d.sent_samples)
    ok = ack is not None and not missing and not multi and not not_inh
    ev = ["asked rate %s Hz; sent %d samples (seq %d..%d) in 2.0 s; %d Contacts back" % (
        d.sample_rate, len(sent), first, last, len(cs)),
        "missing answers: %d %s; answered more than once: %d %s; answers to unsent seqs: %s" % (
        len(missing), missing[:10], len(multi), multi[:10], extra[:10]),
        "Contacts not (force 0 + inhibited bit): %d %s" % (len(not_inh), not_inh[:3]),
        "example Contact: %r" % (cs[len(cs) // 2] if cs else None),
        "Contacts after the stream stopped (unsolicited stale/close): %r" % late,
        "TimePongs in the seq space: %d" % d.pongs,
        "device-side round trip over pty: p50 %.2f ms, max %.2f ms" % (
            lat[len(lat) // 2], lat[-1]) if lat else "no latency",
        "rig stdout: " + tail(out, 8)]
    report("2 samples at the asked rate answered one-for-one, force-inhibited", ok, ev)


@item
def item3_length_and_overlong():
    d = Device("rig")
    d.wait_open()
    d.handshake()
    d.run_for(0.3)
    ev = []
    probes = {}
    # (a) control: the longest valid frame, a RigSample with len 240 (a longer payload MUST be
    # accepted, SPEC §3.3), 262 COBS bytes. It should be answered.
    pl = sample_payload(ins=1000) + bytes(220)
    s = d.seq = (d.seq + 1) & 0xFFFF
    w = wire(SAMPLE, s, pl)
    d.send(w)
    d.sent_samples[s] = time.monotonic()
    probes["len240 (control, 262 COBS bytes)"] = (s, len(w) - 1, True)
    d.run_for(0.05)
    # (b) len 241, CRC valid. Payload chosen with zeros so that COBS gives 262 bytes (decoded, then
    # refused on length alone).
    pl = sample_payload(ins=1000) + bytes(221)
    s = d.seq = (d.seq + 1) & 0xFFFF
    w = wire(SAMPLE, s, pl)
    d.send(w)
    probes["len241 valid CRC (%d COBS bytes)" % (len(w) - 1)] = (s, len(w) - 1, False)
    d.run_for(0.05)
    # (c) len 242, CRC valid: 263 COBS bytes -> overlong
    pl = sample_payload(ins=1000) + bytes(222)
    s = d.seq = (d.seq + 1) & 0xFFFF
    w = wire(SAMPLE, s, pl)
    d.send(w)
    probes["len242 (%d COBS bytes: overlong)" % (len(w) - 1)] = (s, len(w) - 1, False)
    d.run_for(0.05)
    # (d) a 263-byte run without delimiter whose tail is a complete, valid RigSample encoding:
    # the receiver must stop storing at 262 and resync at the 0x00, so that sample is lost too.
    s = d.seq = (d.seq + 1) & 0xFFFF
    good = wire(SAMPLE, s, sample_payload(ins=1000))[:-1]
    run = bytes([0x55]) * (263 - len(good)) + good
    assert len(run) == 263 and 0 not in run
    d.send(run + b"\x00")
    probes["263-byte run without delimiter (a valid sample in its tail)"] = (s, 263, False)
    d.run_for(0.05)
    # (e) 263 bytes of 0xFF-ish garbage then a delimiter
    d.send(bytes([0xA5]) * 263 + b"\x00")
    # then the stream goes on: the next sample must be answered
    s_after = d.seq + 1
    d.run_for(0.3)
    out, err = d.stop()
    answered = {c.contact()["answers_seq"] for c in d.contacts()}
    ok = True
    for name, (s, n, want) in probes.items():
        got = s in answered
        good_ = got == want
        ok = ok and good_
        ev.append("%s %s seq=%d: %s (expected %s)" % ("ok  " if good_ else "BAD ", name, s,
                                                     "answered" if got else "not answered",
                                                     "answered" if want else "not answered"))
    resumed = s_after in answered
    ok = ok and resumed
    ev.append("%s sample after the junk (seq %d) answered: %s" % (
        "ok  " if resumed else "BAD ", s_after, resumed))
    ev.append("rig stdout: " + tail(out, 8))
    report("3 len 241 and 263-byte runs discarded", ok, ev)


@item
def item4_duplicate_and_older():
    d = Device("rig")
    d.wait_open()
    d.handshake()
    d.run_for(0.3)
    base = d.seq + 1
    d.sample(seq=base)              # in order
    d.run_for(0.02, stream=False)
    d.sample(seq=base)              # duplicate (d = 0)
    d.run_for(0.02, stream=False)
    d.sample(seq=(base - 5) & 0xFFFF)  # older (d = 65531)
    d.run_for(0.02, stream=False)
    d.sample(seq=(base + 40000) & 0xFFFF)  # d = 40000 -> older per the table (32769..65535)
    d.run_for(0.02, stream=False)
    d.seq = base
    nxt = d.sample()                # base + 1, in order
    d.run_for(0.03, stream=False)   # < stale_after_ms: no unsolicited Contact yet
    ans = [c.contact()["answers_seq"] for c in d.contacts()]
    d.run_for(0.2, stream=False)
    out, err = d.stop()
    n_base = ans.count(base)
    n_old = ans.count((base - 5) & 0xFFFF)
    n_old2 = ans.count((base + 40000) & 0xFFFF)
    n_next = ans.count(nxt)
    # answers to the older seq (base-5) may legitimately exist from the earlier stream: count
    # only answers after the probe; simplest: base-5 was answered once in the stream already.
    import re
    m = re.search(r"sequence gaps (\d+), duplicates (\d+)", out)
    gaps, dups = (int(m.group(1)), int(m.group(2))) if m else (None, None)
    ok = n_base == 1 and n_old <= 1 and n_old2 == 0 and n_next == 1 and gaps == 0 and dups == 3
    ev = ["sent seq %d, %d (dup), %d (older, d=65531), %d (older, d=40000), %d (next)" % (
        base, base, (base - 5) & 0xFFFF, (base + 40000) & 0xFFFF, nxt),
        "Contacts answering: %d->%d times, %d->%d (1 expected: its original answer), "
        "%d->%d, %d->%d" % (base, n_base, (base - 5) & 0xFFFF, n_old, (base + 40000) & 0xFFFF,
                           n_old2, nxt, n_next),
        "last answers_seq seen: %s" % ans[-6:],
        "counters: sequence gaps %s (0 expected), duplicates %s (3 expected: SPEC counts "
        "duplicates and older frames; the rig's counter has one name for both)" % (gaps, dups),
        "rig stdout: " + tail(out, 8)]
    report("4 duplicate and older seq not answered", ok, ev)


@item
def item5_version_error_rate():
    d = Device("rig")
    d.wait_open()
    d.handshake()
    d.run_for(0.3)
    t_first = time.monotonic()
    # 50 frames with major 2 in a row (valid CRC), then keep the link going
    for i in range(50):
        d.send_frame(SAMPLE, sample_payload(), major=2, minor=0)
    d.run_for(0.8)
    errs1 = [f for f in d.frames if f.id == ERROR]
    # a second burst 1.2 s after the first: a second Error is allowed (once per second)
    d.run_for(0.5)
    for i in range(50):
        d.send_frame(SAMPLE, sample_payload(), major=2, minor=0)
    d.run_for(0.5)
    out, err = d.stop()
    errs = [f for f in d.frames if f.id == ERROR]
    ev = ["sent 50 major-2 frames at t=0 and 50 more at t=%.2f s" % (1.3,),
          "Errors after the first burst: %d; in total: %d" % (len(errs1), len(errs))]
    for f in errs:
        code, text = f.error()
        ev.append("  Error v%d.%d seq=%d at t=+%.3f s: code %d text %r" % (
            f.major, f.minor, f.seq, f.t - t_first, code, text))
    ok = (len(errs1) == 1 and errs1[0].error()[0] == 1 and 1 <= len(errs) <= 2 and
          all(f.error()[0] == 1 for f in errs))
    if len(errs) == 2:
        ok = ok and errs[1].t - errs[0].t >= 1.0
    ev.append("rig stdout: " + tail(out, 8))
    report("5 foreign major -> one Error code 1 per second", ok, ev)


@item
def item6_timeping():
    d = Device("rig")
    d.wait_open()
    d.handshake()
    d.run_for(3.6)
    out, err = d.stop()
    pings = [f for f in d.frames if f.id == PING]
    gaps = [round(b.t - a.t, 3) for a, b in zip(pings, pings[1:])]
    ok = len(pings) >= 3 and all(0.8 <= g <= 1.2 for g in gaps) and d.pongs == len(pings)
    ev = ["streamed 3.6 s; TimePings: %d, intervals %s s; TimePongs sent: %d" % (
        len(pings), gaps, d.pongs)]
    for f in pings[:2]:
        ev.append("  TimePing %r len=%d host_t0_us=%d raw=%s" % (
            f, f.len, struct.unpack_from("<Q", f.payload)[0], f.raw.hex()))
    ev.append("rig stdout: " + tail(out, 10))
    report("6 TimePing about once a second, answered with TimePong", ok, ev)


@item
def item7_hellorequest():
    d = Device("rig")
    d.wait_open()
    t0 = time.monotonic()
    f = d.wait_for(lambda f: f.id == HELLOREQ, 2.0, stream=True, ins=1000)
    first_sample_t = min(d.sent_samples.values()) if d.sent_samples else t0
    ev = []
    ok = f is not None
    if f:
        dt = (f.t - first_sample_t) * 1000
        ev.append("HelloRequest %r raw=%s %.1f ms after the first sample" % (f, f.raw.hex(), dt))
        ok = ok and f.len == 0 and dt <= 150
        # keep streaming without Hello for 0.5 s: HelloRequests at most once per 100 ms
        d.run_for(0.5, ins=1000)
        reqs = [g for g in d.frames if g.id == HELLOREQ]
        gaps = [round((b.t - a.t) * 1000) for a, b in zip(reqs, reqs[1:])]
        rate_ok = all(g >= 90 for g in gaps)
        ev.append("%s HelloRequests while streaming 0.5 s more without Hello: %d, gaps ms %s" % (
            "ok  " if rate_ok else "BAD ", len(reqs), gaps[:12]))
        ok = ok and rate_ok
        pre = [c.contact() for c in d.contacts()]
        pre_ok = all(c["inhibited"] and c["force_mn"] == 0 for c in pre)
        ev.append("%s Contacts before handshake: %d, all force 0 + inhibited: %s" % (
            "ok  " if pre_ok else "BAD ", len(pre), pre_ok))
        # answer with Hello at once
        t1 = time.monotonic()
        d.hello()
        ack = d.wait_for(lambda g: g.id == HELLOACK, 1.0, stream=True, ins=1000)
        if ack:
            ev.append("ok   HelloAck %r %.1f ms after our Hello: %r (host seqs of the last "
                      "HelloRequests: %s)" % (ack, (ack.t - t1) * 1000, ack.helloack(),
                                              [g.seq for g in d.frames if g.id == HELLOREQ][-3:]))
            d.run_for(0.3, ins=1000)
            reqs_after = [g for g in d.frames if g.id == HELLOREQ and g.t > ack.t]
            ev.append("%s HelloRequests after the HelloAck: %d" % (
                "ok  " if not reqs_after else "BAD ", len(reqs_after)))
            ok = ok and not reqs_after
        else:
            ev.append("BAD  no HelloAck within 1 s of our Hello")
            ok = False
    else:
        ev.append("no HelloRequest within 2 s of streaming; frames: %r" % d.frames[:10])
    out, err = d.stop()
    ev.append("rig stdout: " + tail(out, 8))
    report("7 HelloRequest to a rig streaming without Hello", ok, ev)


def write_config():
    cfg = os.path.join(WORK, "daemon.toml")
    cache = os.path.join(WORK, "s.ebscene")
    with open(cfg, "w") as fh:
        fh.write('[scene]\nsource = "phantom"\ntriangles = 20000\ncache = "%s"\n'
                 '[service]\nrender = false\n' % cache)
    return cfg


@item
def item8_daemon_fault_and_stale():
    cfg = write_config()
    d = Device("run", config=cfg)
    d.wait_open()
    ev = []
    ack = d.handshake(timeout=60.0)  # the first start bakes the scene
    if not ack:
        out, err = d.stop()
        report("8 daemon: encoder fault and staleness", False,
               ["no HelloAck within 60 s", "stderr: " + tail(err, 12)])
        return
    a = ack.helloack()
    ev.append("HelloAck from the daemon: %r" % a)
    # look for a pose in contact with the wall: sweep insertion and the up/down knob
    found = None
    for ud in (0, 20000, -20000, 60000, -60000):
        for ins in range(0, 400001, 20000):
            d.run_for(0.02, ins=ins, ud=ud)
            cs = [c.contact() for c in d.contacts()[-3:]]
            if cs and cs[-1]["in_contact"] and cs[-1]["depth_um"] > 0:
                found = dict(ins=ins, ud=ud)
                break
        if found:
            break
    pose = found or dict(ins=100000, ud=0)
    ev.append("pose used: %r (%s)" % (pose, "in contact" if found else "no contact found in sweep"))
    # hold the pose long enough for the force ramp
    d.run_for(1.5, **pose)
    c_ok = d.contacts()[-1].contact()
    ev.append("last Contact before the fault: %r" % c_ok)
    # encoder fault
    s_fault = d.sample(status=1, **pose)
    f = d.wait_for(lambda g: g.id == CONTACT and g.contact()["answers_seq"] == s_fault, 0.5)
    ok = True
    if f:
        c = f.contact()
        good = c["inhibited"] and c["force_mn"] == 0
        ev.append("%s Contact for the encoder-fault sample seq %d: %r" % (
            "ok  " if good else "BAD ", s_fault, c))
        ok = ok and good
    else:
        ev.append("BAD  no Contact for the encoder-fault sample")
        ok = False
    # clear the fault and stream again for a while
    d.run_for(1.0, **pose)
    last_c = [g for g in d.contacts()][-1]
    lc = last_c.contact()
    ev.append("last answered Contact before silence: %r" % lc)
    # go silent for 2 x stale_after_ms (still answering TimePings would send frames: stop that)
    d.auto_pong = False
    silence = 2 * d.stale_ms / 1000.0
    t_silent = d.last_write  # the last byte we wrote: the host's last valid frame
    n_before = len(d.frames)
    d.run_for(silence, stream=False)
    new = d.frames[n_before:]
    uns = [g for g in new if g.id == CONTACT]
    ev.append("stale_after_ms %d; silent %.0f ms; frames from host meanwhile: %s" % (
        d.stale_ms, silence * 1000, [(repr(g), round((g.t - t_silent) * 1000, 1)) for g in new]))
    if len(uns) == 1:
        u = uns[0].contact()
        checks = [
            ("answers_seq repeats the last answered (%d)" % lc["answers_seq"],
             u["answers_seq"] == lc["answers_seq"]),
            ("force 0", u["force_mn"] == 0),
            ("inhibited bit", u["inhibited"]),
            ("depth repeats last (%d)" % lc["depth_um"], u["depth_um"] == lc["depth_um"]),
            ("normal repeats last %r" % (lc["normal"],), u["normal"] == lc["normal"]),
            ("in-contact bit repeats last (%s)" % lc["in_contact"],
             u["in_contact"] == lc["in_contact"]),
            ("arrives after >= stale_after_ms of silence",
             (uns[0].t - t_silent) * 1000 >= d.stale_ms * 0.9),
        ]
        ev.append("unsolicited Contact %.1f ms into the silence: %r raw=%s" % (
            (uns[0].t - t_silent) * 1000, u, uns[0].raw.hex()))
        for n, c in checks:
            ev.append("%s %s" % ("ok  " if c else "BAD ", n))
            ok = ok and c
    else:
        ev.append("BAD  expected exactly one unsolicited Contact, got %d" % len(uns))
        ok = False
    # recovery: a RigSample brings it back (force ramps in again)
    d.auto_pong = True
    d.run_for(0.3, **pose)
    out, err = d.stop()
    ev.append("daemon stdout: " + tail(out, 6))
    ev.append("daemon stderr: " + tail(err, 10))
    report("8 daemon: encoder fault inhibits force; stale -> one zero-force Contact", ok, ev)


@item
def item9_unknown_ids_and_the_stale_contact():
    """1.1 revision 2: §3.1 (unknown ids and bad payloads are no gaps), §4.4 (the unsolicited
    Contact answers the last RigSample, not a later Heartbeat)."""
    d = Device("rig")
    d.wait_open()
    ev = []
    ok = d.handshake() is not None
    last_sample = None
    for i in range(45):
        if i % 3 == 0:
            last_sample = d.sample(ins=1000)
        elif i % 3 == 1:
            d.send_frame(0x55, b"\x01\x02\x03")  # a message of a newer minor
        else:
            d.send_frame(ERROR, struct.pack("<HBB", 0xFFFF, 100, 0) + b"x")  # text_len 100 > 64
        d.poll(0.002)
    d.auto_pong = False
    n_before = len(d.frames)
    hb = d.send_frame(HEARTBEAT, struct.pack("<I", 1))
    d.run_for(0.3, stream=False)
    uns = [g.contact() for g in d.frames[n_before:] if g.id == CONTACT]
    good = len(uns) == 1 and uns[0]["answers_seq"] == last_sample and uns[0]["force_mn"] == 0
    ev.append("%s unsolicited Contacts after the Heartbeat (seq %d) and silence: %r; the last "
              "sample was seq %d" % ("ok  " if good else "BAD ", hb, uns, last_sample))
    ok = ok and good
    out, err = d.stop()
    gaps_ok = "sequence gaps 0," in out and "unknown 15," in out
    ev.append("%s 15 unknown ids and 15 bad payloads in a lossless stream: %s" % (
        "ok  " if gaps_ok else "BAD ", tail(out, 3)))
    report("9 unknown ids are no gaps; the stale Contact answers the last sample", ok and gaps_ok, ev)


@item
def item10_10_rig_across_a_daemon_restart():
    """1.1 revision 2, §8.5: a 1.0 device (header minor 0, deaf to HelloRequest) streams on while
    the daemon restarts; the same device session gets its force back within 1 s."""
    cfg = write_config()
    run = os.path.join(WORK, "run")
    os.makedirs(run, exist_ok=True)
    env = dict(os.environ, RUNTIME_DIRECTORY=run)
    d = Device("run", config=cfg, env=env)
    d.minor = 0
    d.drop_when_full = True
    d.wait_open()
    ev = []
    ack = d.handshake(timeout=60.0)
    if not ack:
        out, err = d.stop()
        report("10 a 1.0 rig across a daemon restart", False, ["no HelloAck", tail(err, 8)])
        return
    d.run_for(1.0, ins=1000)
    allowed = [c for c in d.contacts()[-50:] if not c.contact()["inhibited"]]
    ev.append("%s force allowed before the restart (%d of the last 50 Contacts)" % (
        "ok  " if allowed else "BAD ", len(allowed)))
    kept = os.path.exists(os.path.join(run, "rig-link.json"))
    ev.append("%s handshake kept in $RUNTIME_DIRECTORY/rig-link.json" % ("ok  " if kept else "BAD "))
    n = len(d.frames)
    d.restart_daemon()
    t_restart = time.monotonic()
    d.run_for(3.0, ins=1000)
    after = [g for g in d.frames[n:] if g.id == CONTACT and g.t > t_restart]
    first = after[0].t if after else None
    back = next((g.t for g in after if not g.contact()["inhibited"]), None)
    ms = (back - first) * 1000 if (first and back) else None
    good = ms is not None and ms < 1000
    ev.append("%s restarted daemon: first answer %s s after the restart, force allowed %s ms "
              "after that (goal < 1000)" % ("ok  " if good else "BAD ",
                                             "%.2f" % (first - t_restart) if first else "-",
                                             "%.1f" % ms if ms is not None else "never"))
    out, err = d.stop()
    resumed = "resumed without a Hello" in err
    ev.append("%s daemon log says it resumed: %s" % ("ok  " if resumed else "BAD ",
                                                      [l for l in err.splitlines() if "resum" in l][-1:]))
    report("10 a 1.0 rig gets its force back across a daemon restart", bool(allowed) and kept and good and resumed, ev)


def main():
    if not os.path.exists(BIN):
        print("no binary at %s" % BIN)
        return 2
    only = sys.argv[1:]
    items = [item1_handshake, item2_samples_answered, item3_length_and_overlong,
             item4_duplicate_and_older, item5_version_error_rate, item6_timeping,
             item7_hellorequest, item8_daemon_fault_and_stale,
             item9_unknown_ids_and_the_stale_contact, item10_10_rig_across_a_daemon_restart]
    for fn in items:
        if only and not any(fn.__name__.startswith("item" + o) for o in only):
            continue
        fn()
    print()
    failed = [n for n, ok in RESULTS if not ok]
    print("%d/%d items passed%s" % (len(RESULTS) - len(failed), len(RESULTS),
                                   (": FAILED " + ", ".join(failed)) if failed else ""))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
