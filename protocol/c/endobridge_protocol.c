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

size_t ebp_encode_frame(uint8_t id, uint16_t seq, uint64_t time_us, const uint8_t *payload,
                        uint16_t len, uint8_t *out, size_t cap) {
    uint8_t body[EBP_MAX_BODY];
    if (len > EBP_MAX_PAYLOAD) return 0;
    size_t n = EBP_HEADER_LEN + len + 4;
    if (cap < n + (n + 253) / 254 + 1) return 0;
    body[0] = EBP_MAJOR;
    body[1] = EBP_MINOR;
    body[2] = id;
    body[3] = 0;
    put16(body + 4, seq);
    put16(body + 6, len);
    put64(body + 8, time_us);
    if (len) memcpy(body + EBP_HEADER_LEN, payload, len);
    put32(body + EBP_HEADER_LEN + len, ebp_crc32c(body, EBP_HEADER_LEN + len));
    size_t k = ebp_cobs_encode(body, n, out);
    out[k] = 0;
    return k + 1;
}

ebp_status ebp_decode_body(const uint8_t *body, size_t len, ebp_header *h, const uint8_t **payload) {
    if (len < EBP_HEADER_LEN + 4) return EBP_ERR_TRUNCATED;
    if (ebp_crc32c(body, len - 4) != get32(body + len - 4)) return EBP_ERR_CRC;
    h->major = body[0];
    h->minor = body[1];
    h->id = body[2];
    h->flags = body[3];
    h->seq = get16(body + 4);
    h->len = get16(body + 6);
    h->time_us = get64(body + 8);
    if (h->major != EBP_MAJOR) return EBP_ERR_VERSION;
    /* len over 240 is refused on its own, even when the bytes and the CRC agree with it */
    if ((size_t)h->len != len - EBP_HEADER_LEN - 4 || h->len > EBP_MAX_PAYLOAD) return EBP_ERR_LENGTH;
    *payload = body + EBP_HEADER_LEN;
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
}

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
}

void ebp_unpack_hello(const uint8_t *p, uint16_t len, ebp_hello *m) {
    uint8_t b[EBP_HELLO_LEN];
    padded(p, len, b, sizeof b);
    m->device_id = get32(b);
    m->firmware_version = get32(b + 4);
    m->capabilities = get32(b + 8);
    m->max_rate_hz = get16(b + 12);
}

void ebp_pack_hello_ack(const ebp_hello_ack *m, uint8_t out[EBP_HELLO_ACK_LEN]) {
    put32(out, m->host_version);
    put32(out + 4, m->accepted_capabilities);
    put16(out + 8, m->sample_rate_hz);
    put16(out + 10, m->stale_after_ms);
}

void ebp_unpack_hello_ack(const uint8_t *p, uint16_t len, ebp_hello_ack *m) {
    uint8_t b[EBP_HELLO_ACK_LEN];
    padded(p, len, b, sizeof b);
    m->host_version = get32(b);
    m->accepted_capabilities = get32(b + 4);
    m->sample_rate_hz = get16(b + 8);
    m->stale_after_ms = get16(b + 10);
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
