/* endobridge rig protocol 1.1: reference implementation. See endobridge_protocol.h. */
#include "endobridge_protocol.h"

#include <string.h>

uint32_t ebp_crc32c(const uint8_t *data, size_t len) {
    uint32_t crc = 0xFFFFFFFFu;
    for (size_t i = 0; i < len; i++) {
        crc ^= data[i];
        for (int k = 0; k < 8; k++) crc = (crc & 1u) ? (crc >> 1) ^ 0x82F63B78u : crc >> 1;
    }
    return crc ^ 0xFFFFFFFFu;
}

size_t ebp_cobs_encode(const uint8_t *in, size_t len, uint8_t *out) {
    size_t code_at = 0, o = 1;
    uint8_t code = 1;
    for (size_t i = 0; i < len; i++) {
        if (in[i] == 0) {
            out[code_at] = code;
            code_at = o++;
            code = 1;
        } else {
            out[o++] = in[i];
            if (++code == 0xFF) {
                out[code_at] = code;
                /* Cheshire & Baker: a full block at the very end is not followed by an
                 * empty 0x01 block */
                if (i + 1 == len) return o;
                code_at = o++;
                code = 1;
            }
        }
    }
    out[code_at] = code;
    return o;
}

int ebp_cobs_decode(const uint8_t *in, size_t len, uint8_t *out, size_t cap, size_t *out_len) {
    size_t i = 0, o = 0;
    while (i < len) {
        uint8_t code = in[i++];
        if (code == 0) return -1;
        if (i + (size_t)(code - 1) > len) return -1;
        for (uint8_t k = 1; k < code; k++) {
            if (o >= cap || in[i] == 0) return -1;
            out[o++] = in[i++];
        }
        /* a block shorter than 254 bytes stands for a zero, except at the very end */
        if (code != 0xFF && i < len) {
            if (o >= cap) return -1;
            out[o++] = 0;
        }
    }
    *out_len = o;
    return 0;
}

static void put16(uint8_t *p, uint16_t v) { p[0] = (uint8_t)v; p[1] = (uint8_t)(v >> 8); }
static void put32(uint8_t *p, uint32_t v) { for (int k = 0; k < 4; k++) p[k] = (uint8_t)(v >> (8 * k)); }
static void put64(uint8_t *p, uint64_t v) { for (int k = 0; k < 8; k++) p[k] = (uint8_t)(v >> (8 * k)); }
static uint16_t get16(const uint8_t *p) { return (uint16_t)(p[0] | (p[1] << 8)); }
static uint32_t get32(const uint8_t *p) {
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) | ((uint32_t)p[3] << 24);
}
static uint64_t get64(const uint8_t *p) { return (uint64_t)get32(p) | ((uint64_t)get32(p + 4) << 32); }

/* header, payload and CRC into body; returns the body length (before any tag) */
static size_t put_body(uint8_t *body, uint8_t id, uint8_t flags, uint16_t seq, uint64_t time_us,
                       const uint8_t *payload, uint16_t len) {
    body[0] = EBP_MAJOR;
    body[1] = EBP_MINOR;
    body[2] = id;
    body[3] = flags;
    put16(body + 4, seq);
    put16(body + 6, len);
    put64(body + 8, time_us);
    if (len) memcpy(body + EBP_HEADER_LEN, payload, len);
    put32(body + EBP_HEADER_LEN + len, ebp_crc32c(body, EBP_HEADER_LEN + len));
    return EBP_HEADER_LEN + (size_t)len + 4;
}

static size_t cobs_frame(const uint8_t *body, size_t n, uint8_t *out, size_t cap) {
    if (cap < n + (n + 253) / 254 + 1) return 0;
    size_t k = ebp_cobs_encode(body, n, out);
    out[k] = 0;
    return k + 1;
}

size_t ebp_encode_frame(uint8_t id, uint16_t seq, uint64_t time_us, const uint8_t *payload,
                        uint16_t len, uint8_t *out, size_t cap) {
    uint8_t body[EBP_MAX_BODY];
    if (len > EBP_MAX_PAYLOAD) return 0;
    size_t n = put_body(body, id, 0, seq, time_us, payload, len);
    return cobs_frame(body, n, out, cap);
}

/* the checks of SPEC.md §2 steps 3-6 for a signed or unsigned body; *tag is NULL unsigned */
static ebp_status parse_body(const uint8_t *body, size_t len, ebp_header *h, const uint8_t **payload,
                             const uint8_t **tag) {
    if (len < EBP_HEADER_LEN + 4) return EBP_ERR_TRUNCATED;
    /* the flags are not covered yet: a damaged SIGNED bit moves the CRC, which then fails */
    int signed_body = (body[3] & EBP_FLAG_SIGNED) != 0;
    size_t tag_len = signed_body ? EBP_TAG_LEN : 0;
    size_t max = signed_body ? EBP_MAX_SIGNED_PAYLOAD : EBP_MAX_PAYLOAD;
    if (len < EBP_HEADER_LEN + 4 + tag_len) return EBP_ERR_TRUNCATED;
    size_t covered = len - tag_len;
    if (ebp_crc32c(body, covered - 4) != get32(body + covered - 4)) return EBP_ERR_CRC;
    h->major = body[0];
    h->minor = body[1];
    h->id = body[2];
    h->flags = body[3];
    h->seq = get16(body + 4);
    h->len = get16(body + 6);
    h->time_us = get64(body + 8);
    if (h->major != EBP_MAJOR) return EBP_ERR_VERSION;
    /* len over 240 (224 signed) is refused on its own, even when the bytes and the CRC agree */
    if ((size_t)h->len != covered - EBP_HEADER_LEN - 4 || h->len > max) return EBP_ERR_LENGTH;
    *payload = body + EBP_HEADER_LEN;
    *tag = signed_body ? body + covered : NULL;
    return EBP_OK;
}

ebp_status ebp_decode_body(const uint8_t *body, size_t len, ebp_header *h, const uint8_t **payload) {
    const uint8_t *tag;
    ebp_status st = parse_body(body, len, h, payload, &tag);
    if (st == EBP_OK && tag) return EBP_ERR_AUTH_UNEXPECTED;
    return st;
}

/* ---- SHA-256 (FIPS 180-4) ---- */

typedef struct {
    uint32_t h[8];
    uint64_t bytes;
    uint8_t buf[64];
    size_t n;
} sha256_ctx;

static const uint32_t K256[64] = {
    0x428a2f98u, 0x71374491u, 0xb5c0fbcfu, 0xe9b5dba5u, 0x3956c25bu, 0x59f111f1u, 0x923f82a4u, 0xab1c5ed5u,
    0xd807aa98u, 0x12835b01u, 0x243185beu, 0x550c7dc3u, 0x72be5d74u, 0x80deb1feu, 0x9bdc06a7u, 0xc19bf174u,
    0xe49b69c1u, 0xefbe4786u, 0x0fc19dc6u, 0x240ca1ccu, 0x2de92c6fu, 0x4a7484aau, 0x5cb0a9dcu, 0x76f988dau,
    0x983e5152u, 0xa831c66du, 0xb00327c8u, 0xbf597fc7u, 0xc6e00bf3u, 0xd5a79147u, 0x06ca6351u, 0x14292967u,
    0x27b70a85u, 0x2e1b2138u, 0x4d2c6dfcu, 0x53380d13u, 0x650a7354u, 0x766a0abbu, 0x81c2c92eu, 0x92722c85u,
    0xa2bfe8a1u, 0xa81a664bu, 0xc24b8b70u, 0xc76c51a3u, 0xd192e819u, 0xd6990624u, 0xf40e3585u, 0x106aa070u,
    0x19a4c116u, 0x1e376c08u, 0x2748774cu, 0x34b0bcb5u, 0x391c0cb3u, 0x4ed8aa4au, 0x5b9cca4fu, 0x682e6ff3u,
    0x748f82eeu, 0x78a5636fu, 0x84c87814u, 0x8cc70208u, 0x90befffau, 0xa4506cebu, 0xbef9a3f7u, 0xc67178f2u};

static uint32_t ror(uint32_t x, int n) { return (x >> n) | (x << (32 - n)); }

static void sha256_block(uint32_t h[8], const uint8_t *p) {
    uint32_t w[64], v[8];
    for (int i = 0; i < 16; i++)
        w[i] = ((uint32_t)p[4 * i] << 24) | ((uint32_t)p[4 * i + 1] << 16) | ((uint32_t)p[4 * i + 2] << 8) | p[4 * i + 3];
    for (int i = 16; i < 64; i++) {
        uint32_t s0 = ror(w[i - 15], 7) ^ ror(w[i - 15], 18) ^ (w[i - 15] >> 3);
        uint32_t s1 = ror(w[i - 2], 17) ^ ror(w[i - 2], 19) ^ (w[i - 2] >> 10);
        w[i] = w[i - 16] + s0 + w[i - 7] + s1;
    }
    for (int i = 0; i < 8; i++) v[i] = h[i];
    for (int i = 0; i < 64; i++) {
        uint32_t s1 = ror(v[4], 6) ^ ror(v[4], 11) ^ ror(v[4], 25);
        uint32_t ch = (v[4] & v[5]) ^ (~v[4] & v[6]);
        uint32_t t1 = v[7] + s1 + ch + K256[i] + w[i];
        uint32_t s0 = ror(v[0], 2) ^ ror(v[0], 13) ^ ror(v[0], 22);
        uint32_t maj = (v[0] & v[1]) ^ (v[0] & v[2]) ^ (v[1] & v[2]);
        uint32_t t2 = s0 + maj;
        v[7] = v[6]; v[6] = v[5]; v[5] = v[4]; v[4] = v[3] + t1;
        v[3] = v[2]; v[2] = v[1]; v[1] = v[0]; v[0] = t1 + t2;
    }
    for (int i = 0; i < 8; i++) h[i] += v[i];
}

static void sha256_init(sha256_ctx *c) {
    static const uint32_t h0[8] = {0x6a09e667u, 0xbb67ae85u, 0x3c6ef372u, 0xa54ff53au,
                                   0x510e527fu, 0x9b05688cu, 0x1f83d9abu, 0x5be0cd19u};
    memcpy(c->h, h0, sizeof h0);
    c->bytes = 0;
    c->n = 0;
}

static void sha256_update(sha256_ctx *c, const uint8_t *p, size_t len) {
    c->bytes += len;
    while (len) {
        size_t take = 64 - c->n < len ? 64 - c->n : len;
        memcpy(c->buf + c->n, p, take);
        c->n += take;
        p += take;
        len -= take;
        if (c->n == 64) {
            sha256_block(c->h, c->buf);
            c->n = 0;
        }
    }
}

static void sha256_final(sha256_ctx *c, uint8_t out[32]) {
    uint64_t bits = c->bytes * 8;
    uint8_t pad = 0x80, zero = 0, len_be[8];
    sha256_update(c, &pad, 1);
    while (c->n != 56) sha256_update(c, &zero, 1);
    for (int k = 0; k < 8; k++) len_be[k] = (uint8_t)(bits >> (56 - 8 * k));
    sha256_update(c, len_be, 8);
    for (int i = 0; i < 8; i++)
        for (int k = 0; k < 4; k++) out[4 * i + k] = (uint8_t)(c->h[i] >> (24 - 8 * k));
}

void ebp_sha256(const uint8_t *data, size_t len, uint8_t out[32]) {
    sha256_ctx c;
    sha256_init(&c);
    sha256_update(&c, data, len);
    sha256_final(&c, out);
}

/* HMAC-SHA256 over the concatenation of two parts (the tag's nonce and body) */
static void hmac2(const uint8_t *key, size_t key_len, const uint8_t *a, size_t a_len, const uint8_t *b,
                  size_t b_len, uint8_t out[32]) {
    uint8_t k[64], pad[64], inner[32];
    sha256_ctx c;
    memset(k, 0, sizeof k);
    if (key_len > 64) ebp_sha256(key, key_len, k);
    else if (key_len) memcpy(k, key, key_len);
    for (int i = 0; i < 64; i++) pad[i] = (uint8_t)(k[i] ^ 0x36);
    sha256_init(&c);
    sha256_update(&c, pad, 64);
    if (a_len) sha256_update(&c, a, a_len);
    if (b_len) sha256_update(&c, b, b_len);
    sha256_final(&c, inner);
    for (int i = 0; i < 64; i++) pad[i] = (uint8_t)(k[i] ^ 0x5c);
    sha256_init(&c);
    sha256_update(&c, pad, 64);
    sha256_update(&c, inner, 32);
    sha256_final(&c, out);
}

void ebp_hmac_sha256(const uint8_t *key, size_t key_len, const uint8_t *data, size_t len,
                     uint8_t out[32]) {
    hmac2(key, key_len, data, len, NULL, 0, out);
}

void ebp_tag(const uint8_t key[EBP_KEY_LEN], uint64_t nonce, const uint8_t *covered, size_t len,
             uint8_t out[EBP_TAG_LEN]) {
    uint8_t n[8], full[32];
    put64(n, nonce);
    hmac2(key, EBP_KEY_LEN, n, 8, covered, len, full);
    memcpy(out, full, EBP_TAG_LEN);
}

/* ---- authenticated mode (SPEC.md §9) ---- */

void ebp_auth_init(ebp_auth *a, const uint8_t key[EBP_KEY_LEN], ebp_side side) {
    memcpy(a->key, key, EBP_KEY_LEN);
    a->side = side;
    a->has_session = 0;
    a->session_nonce = 0;
    a->hello_nonce = 0;
    a->has_last = 0;
    a->last_time_us = 0;
}

void ebp_auth_start_session(ebp_auth *a, uint64_t session_nonce) {
    a->has_session = 1;
    a->session_nonce = session_nonce;
    a->has_last = 0;
}

static int is_handshake(uint8_t id) {
    return id == EBP_ID_HELLO || id == EBP_ID_HELLO_REQUEST || id == EBP_ID_HELLO_ACK;
}

int ebp_nonce_for(const ebp_auth *a, uint8_t id, uint64_t *nonce) {
    if (id == EBP_ID_HELLO || id == EBP_ID_HELLO_REQUEST) *nonce = 0;
    else if (id == EBP_ID_HELLO_ACK) *nonce = a->hello_nonce;
    else if (a->has_session) *nonce = a->session_nonce;
    else return 0;
    return 1;
}

size_t ebp_encode_frame_signed(const ebp_auth *a, uint8_t id, uint16_t seq, uint64_t time_us,
                               const uint8_t *payload, uint16_t len, uint8_t *out, size_t cap) {
    uint8_t body[EBP_MAX_BODY];
    uint64_t nonce;
    if (len > EBP_MAX_SIGNED_PAYLOAD || !ebp_nonce_for(a, id, &nonce)) return 0;
    uint8_t flags = (uint8_t)(EBP_FLAG_SIGNED | (a->side == EBP_SIDE_HOST ? EBP_FLAG_FROM_HOST : 0u));
    size_t n = put_body(body, id, flags, seq, time_us, payload, len);
    ebp_tag(a->key, nonce, body, n, body + n);
    return cobs_frame(body, n + EBP_TAG_LEN, out, cap);
}

ebp_status ebp_verify_body(ebp_auth *a, const uint8_t *body, size_t len, ebp_header *h,
                           const uint8_t **payload) {
    const uint8_t *tag;
    uint8_t want[EBP_TAG_LEN], diff = 0;
    uint64_t nonce;
    ebp_status st = parse_body(body, len, h, payload, &tag);
    if (st != EBP_OK) return st;
    if (!tag) return EBP_ERR_AUTH; /* unsigned on a keyed link */
    int from_host = (h->flags & EBP_FLAG_FROM_HOST) != 0;
    if (from_host == (a->side == EBP_SIDE_HOST)) return EBP_ERR_AUTH; /* reflected */
    if (!ebp_nonce_for(a, h->id, &nonce)) return EBP_ERR_AUTH;       /* no session yet */
    ebp_tag(a->key, nonce, body, len - EBP_TAG_LEN, want);
    /* compare every byte, so that the time taken says nothing about where they differ */
    for (int i = 0; i < EBP_TAG_LEN; i++) diff |= (uint8_t)(want[i] ^ tag[i]);
    if (diff) return EBP_ERR_AUTH;
    if (!is_handshake(h->id)) {
        if (a->has_last && h->time_us <= a->last_time_us) return EBP_ERR_REPLAY;
        a->has_last = 1;
        a->last_time_us = h->time_us;
    }
    return EBP_OK;
}

int ebp_known_id(uint8_t id) {
    switch (id) {
    case EBP_ID_HELLO: case EBP_ID_HELLO_ACK: case EBP_ID_HELLO_REQUEST: case EBP_ID_RIG_SAMPLE:
    case EBP_ID_CONTACT: case EBP_ID_HEARTBEAT: case EBP_ID_TIME_PING: case EBP_ID_TIME_PONG:
    case EBP_ID_ERROR:
        return 1;
    default:
        return 0;
    }
}

void ebp_decoder_init(ebp_decoder *d) {
    d->len = 0;
    d->overlong = 0;
    d->auth = NULL;
}

void ebp_decoder_set_auth(ebp_decoder *d, ebp_auth *auth) { d->auth = auth; }

int ebp_decoder_push(ebp_decoder *d, uint8_t byte, ebp_status *st, ebp_header *h,
                     const uint8_t **payload) {
    if (byte != 0) {
        if (d->len < sizeof d->raw) d->raw[d->len++] = byte;
        else d->overlong = 1;
        return 0;
    }
    if (d->len == 0 && !d->overlong) return 0; /* idle fill */
    if (d->overlong) {
        *st = EBP_ERR_OVERLONG;
    } else {
        size_t n;
        if (ebp_cobs_decode(d->raw, d->len, d->body, sizeof d->body, &n) != 0) *st = EBP_ERR_COBS;
        else if (d->auth) *st = ebp_verify_body(d->auth, d->body, n, h, payload);
        else *st = ebp_decode_body(d->body, n, h, payload);
    }
    d->len = 0;
    d->overlong = 0;
    return 1;
}

ebp_seq_step ebp_sequence_step(uint16_t prev, uint16_t seq, uint16_t *missing) {
    uint16_t d = (uint16_t)(seq - prev);
    *missing = 0;
    if (d == 0) return EBP_SEQ_DUPLICATE;
    if (d == 1) return EBP_SEQ_IN_ORDER;
    if (d <= 32768u) {
        *missing = (uint16_t)(d - 1);
        return EBP_SEQ_GAP;
    }
    return EBP_SEQ_OLDER;
}

/* a wrapped 64-bit difference read as two's complement, without implementation-defined casts */
static int64_t as_signed(uint64_t v) { return v > (uint64_t)INT64_MAX ? -(int64_t)(~v) - 1 : (int64_t)v; }

void ebp_time_offset(uint64_t t0, uint64_t t1, uint64_t t2, uint64_t t3, int64_t *offset_us,
                     int64_t *round_trip_us) {
    /* differences mod 2^64, so that clocks that started anywhere do not overflow; C99's
     * integer division rounds toward zero, as the spec asks */
    *offset_us = as_signed((t1 - t0) + (t2 - t3)) / 2;
    *round_trip_us = as_signed((t3 - t0) - (t2 - t1));
}

/* zero-filled view of a payload: copies at most `want` bytes */
static void padded(const uint8_t *p, uint16_t len, uint8_t *buf, size_t want) {
    memset(buf, 0, want);
    if (len) memcpy(buf, p, len < want ? len : want);
}

void ebp_pack_hello(const ebp_hello *m, uint8_t out[EBP_HELLO_LEN]) {
    put32(out, m->device_id);
    put32(out + 4, m->firmware_version);
    put32(out + 8, m->capabilities);
    put16(out + 12, m->max_rate_hz);
    put16(out + 14, 0);
    put64(out + 16, m->hello_nonce);
}

void ebp_unpack_hello(const uint8_t *p, uint16_t len, ebp_hello *m) {
    uint8_t b[EBP_HELLO_LEN];
    padded(p, len, b, sizeof b);
    m->device_id = get32(b);
    m->firmware_version = get32(b + 4);
    m->capabilities = get32(b + 8);
    m->max_rate_hz = get16(b + 12);
    m->hello_nonce = get64(b + 16);
}

void ebp_pack_hello_ack(const ebp_hello_ack *m, uint8_t out[EBP_HELLO_ACK_LEN]) {
    put32(out, m->host_version);
    put32(out + 4, m->accepted_capabilities);
    put16(out + 8, m->sample_rate_hz);
    put16(out + 10, m->stale_after_ms);
    put64(out + 12, m->session_nonce);
}

void ebp_unpack_hello_ack(const uint8_t *p, uint16_t len, ebp_hello_ack *m) {
    uint8_t b[EBP_HELLO_ACK_LEN];
    padded(p, len, b, sizeof b);
    m->host_version = get32(b);
    m->accepted_capabilities = get32(b + 4);
    m->sample_rate_hz = get16(b + 8);
    m->stale_after_ms = get16(b + 10);
    m->session_nonce = get64(b + 12);
}

void ebp_pack_rig_sample(const ebp_rig_sample *s, uint8_t out[EBP_RIG_SAMPLE_LEN]) {
    put32(out, (uint32_t)s->insertion_counts);
    put32(out + 4, (uint32_t)s->roll_counts);
    put32(out + 8, (uint32_t)s->knob_ud_counts);
    put32(out + 12, (uint32_t)s->knob_lr_counts);
    put16(out + 16, s->buttons);
    put16(out + 18, s->status);
}

void ebp_unpack_rig_sample(const uint8_t *p, uint16_t len, ebp_rig_sample *s) {
    uint8_t b[EBP_RIG_SAMPLE_LEN];
    padded(p, len, b, sizeof b);
    s->insertion_counts = (int32_t)get32(b);
    s->roll_counts = (int32_t)get32(b + 4);
    s->knob_ud_counts = (int32_t)get32(b + 8);
    s->knob_lr_counts = (int32_t)get32(b + 12);
    s->buttons = get16(b + 16);
    s->status = get16(b + 18);
}

void ebp_pack_contact(const ebp_contact *c, uint8_t out[EBP_CONTACT_LEN]) {
    put16(out, c->answers_seq);
    out[2] = c->flags;
    out[3] = 0;
    put32(out + 4, (uint32_t)c->depth_um);
    for (int k = 0; k < 3; k++) put16(out + 8 + 2 * k, (uint16_t)c->normal_q15[k]);
    put16(out + 14, 0);
    put32(out + 16, c->force_mn);
}

void ebp_unpack_contact(const uint8_t *p, uint16_t len, ebp_contact *c) {
    uint8_t b[EBP_CONTACT_LEN];
    padded(p, len, b, sizeof b);
    c->answers_seq = get16(b);
    c->flags = b[2];
    c->depth_um = (int32_t)get32(b + 4);
    for (int k = 0; k < 3; k++) c->normal_q15[k] = (int16_t)get16(b + 8 + 2 * k);
    c->force_mn = get32(b + 16);
}

void ebp_pack_heartbeat(uint32_t uptime_ms, uint8_t out[EBP_HEARTBEAT_LEN]) { put32(out, uptime_ms); }

uint32_t ebp_unpack_heartbeat(const uint8_t *p, uint16_t len) {
    uint8_t b[EBP_HEARTBEAT_LEN];
    padded(p, len, b, sizeof b);
    return get32(b);
}

void ebp_pack_time_ping(uint64_t host_t0_us, uint8_t out[EBP_TIME_PING_LEN]) { put64(out, host_t0_us); }

uint64_t ebp_unpack_time_ping(const uint8_t *p, uint16_t len) {
    uint8_t b[EBP_TIME_PING_LEN];
    padded(p, len, b, sizeof b);
    return get64(b);
}

void ebp_pack_time_pong(const ebp_time_pong *m, uint8_t out[EBP_TIME_PONG_LEN]) {
    put64(out, m->host_t0_us);
    put64(out + 8, m->device_rx_us);
    put64(out + 16, m->device_tx_us);
}

void ebp_unpack_time_pong(const uint8_t *p, uint16_t len, ebp_time_pong *m) {
    uint8_t b[EBP_TIME_PONG_LEN];
    padded(p, len, b, sizeof b);
    m->host_t0_us = get64(b);
    m->device_rx_us = get64(b + 8);
    m->device_tx_us = get64(b + 16);
}

uint16_t ebp_pack_error(const ebp_error *m, uint8_t out[EBP_ERROR_MAX_LEN]) {
    uint8_t n = m->text_len > EBP_ERROR_TEXT_MAX ? EBP_ERROR_TEXT_MAX : m->text_len;
    put16(out, m->code);
    out[2] = n;
    out[3] = 0;
    if (n) memcpy(out + 4, m->text, n);
    return (uint16_t)(4 + n);
}

ebp_status ebp_unpack_error(const uint8_t *p, uint16_t len, ebp_error *m) {
    uint8_t b[4];
    padded(p, len, b, sizeof b);
    m->code = get16(b);
    m->text_len = b[2];
    if (m->text_len > EBP_ERROR_TEXT_MAX || 4u + m->text_len > len) return EBP_ERR_BAD_PAYLOAD;
    if (m->text_len) memcpy(m->text, p + 4, m->text_len);
    return EBP_OK;
}
