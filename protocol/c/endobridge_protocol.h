/* endobridge rig protocol 1.1: reference encoder/decoder in C99 for firmware.
 *
 * Normative description: ../SPEC.md. Test vectors: ../vectors/vectors.json.
 * No allocation, no global state; one ebp_decoder per byte stream. The authenticated mode
 * (SPEC.md §9) brings its own SHA-256 and HMAC-SHA256: no dependencies.
 */
#ifndef ENDOBRIDGE_PROTOCOL_H
#define ENDOBRIDGE_PROTOCOL_H

#include <stddef.h>
#include <stdint.h>

#define EBP_MAJOR 1
#define EBP_MINOR 1
#define EBP_HEADER_LEN 16
#define EBP_MAX_PAYLOAD 240
#define EBP_MAX_BODY (EBP_HEADER_LEN + EBP_MAX_PAYLOAD + 4)
/* Most COBS bytes between two delimiters (262): COBS adds one byte per started 254 */
#define EBP_MAX_COBS (EBP_MAX_BODY + (EBP_MAX_BODY + 253) / 254)
/* Largest wire frame, the 0x00 delimiter included (263) */
#define EBP_MAX_FRAME (EBP_MAX_COBS + 1)

#define EBP_ID_HELLO 0x01
#define EBP_ID_HELLO_ACK 0x02
#define EBP_ID_HELLO_REQUEST 0x03
#define EBP_ID_RIG_SAMPLE 0x10
#define EBP_ID_CONTACT 0x20
#define EBP_ID_HEARTBEAT 0x30
#define EBP_ID_TIME_PING 0x40
#define EBP_ID_TIME_PONG 0x41
#define EBP_ID_ERROR 0x7F

/* Header flags (SPEC.md §3, §9) */
#define EBP_FLAG_SIGNED 0x01u
#define EBP_FLAG_FROM_HOST 0x02u

/* Authenticated mode (SPEC.md §9) */
#define EBP_KEY_LEN 32
#define EBP_TAG_LEN 16
#define EBP_MAX_SIGNED_PAYLOAD (EBP_MAX_PAYLOAD - EBP_TAG_LEN)

/* RigSample status bits; any of EBP_STATUS_INHIBITS_FORCE makes the host answer zero force */
#define EBP_STATUS_ENCODER_FAULT 0x0001u
#define EBP_STATUS_MOTOR_FAULT 0x0002u
#define EBP_STATUS_EMERGENCY_STOP 0x0004u
#define EBP_STATUS_HOMED 0x0008u
#define EBP_STATUS_INHIBITS_FORCE 0x0007u

/* Contact flags */
#define EBP_CONTACT_IN_CONTACT 0x01u
#define EBP_CONTACT_FORCE_INHIBITED 0x02u

/* Error codes */
#define EBP_ERROR_UNSUPPORTED_VERSION 1
#define EBP_ERROR_UNKNOWN_MESSAGE 2
#define EBP_ERROR_BAD_PAYLOAD 3
#define EBP_ERROR_OTHER 0xFFFF
#define EBP_ERROR_TEXT_MAX 64

typedef struct {
    uint8_t major, minor, id, flags;
    uint16_t seq, len;
    uint64_t time_us;
} ebp_header;

/* Why a frame was discarded (SPEC.md §2, "Receiving"). The message id and the payload
 * contents are the application's to check: see ebp_known_id and the unpack functions. */
typedef enum {
    EBP_OK = 0,
    EBP_ERR_COBS,
    EBP_ERR_TRUNCATED,
    EBP_ERR_CRC,
    EBP_ERR_LENGTH,
    EBP_ERR_VERSION,
    EBP_ERR_OVERLONG,
    EBP_ERR_BAD_PAYLOAD,
    EBP_ERR_AUTH,            /* unsigned on a keyed link, bad tag, no session yet, reflected */
    EBP_ERR_AUTH_UNEXPECTED, /* a signed frame on a link without a key */
    EBP_ERR_REPLAY           /* a valid tag, but time_us not after the last accepted frame's */
} ebp_status;

/* CRC-32C (Castagnoli): check value 0xE3069283 for "123456789". */
uint32_t ebp_crc32c(const uint8_t *data, size_t len);

/* COBS without the delimiter, as Cheshire & Baker: a final 0xFF block is not followed by an
 * empty 0x01 block. encode: out needs len + (len + 253) / 254 bytes (at least 1); returns
 * bytes written. decode: accepts that extra 0x01 too; returns 0 and sets *out_len, or -1 for
 * invalid COBS or a full buffer. */
size_t ebp_cobs_encode(const uint8_t *in, size_t len, uint8_t *out);
int ebp_cobs_decode(const uint8_t *in, size_t len, uint8_t *out, size_t cap, size_t *out_len);

/* A whole wire frame (COBS body and delimiter) for a payload; returns its length, or 0 if
 * the payload is too long or `cap` too small (EBP_MAX_FRAME always suffices). */
size_t ebp_encode_frame(uint8_t id, uint16_t seq, uint64_t time_us, const uint8_t *payload,
                        uint16_t len, uint8_t *out, size_t cap);

/* Check a decoded body (header, payload, CRC), in the order of SPEC.md §2: truncated, CRC,
 * version, length; a signed body (flags bit 0) is EBP_ERR_AUTH_UNEXPECTED here, on a link
 * without a key. On EBP_OK, *h is filled and *payload points at h->len payload bytes inside
 * `body`. On EBP_ERR_VERSION *h is filled too (to answer with an Error). */
ebp_status ebp_decode_body(const uint8_t *body, size_t len, ebp_header *h, const uint8_t **payload);

/* SHA-256 (FIPS 180-4) and HMAC-SHA256 (RFC 2104), one call each. */
void ebp_sha256(const uint8_t *data, size_t len, uint8_t out[32]);
void ebp_hmac_sha256(const uint8_t *key, size_t key_len, const uint8_t *data, size_t len,
                     uint8_t out[32]);
/* The tag of a signed body: the first 16 bytes of
 * HMAC-SHA256(key, nonce_u64_le | header | payload | crc32c); `covered` is header to CRC. */
void ebp_tag(const uint8_t key[EBP_KEY_LEN], uint64_t nonce, const uint8_t *covered, size_t len,
             uint8_t out[EBP_TAG_LEN]);

typedef enum { EBP_SIDE_HOST = 0, EBP_SIDE_DEVICE = 1 } ebp_side;

/* One end's authentication state for one link (SPEC.md §9): the key, this end's side, the
 * session nonce (from the HelloAck this host sent or this device accepted), the device's
 * current hello_nonce, and the replay guard for what the other side sends. */
typedef struct {
    uint8_t key[EBP_KEY_LEN];
    ebp_side side;
    int has_session;
    uint64_t session_nonce;
    uint64_t hello_nonce;
    int has_last;
    uint64_t last_time_us;
} ebp_auth;

/* No session, hello_nonce 0. */
void ebp_auth_init(ebp_auth *a, const uint8_t key[EBP_KEY_LEN], ebp_side side);
/* A new session: the replay guard starts over. */
void ebp_auth_start_session(ebp_auth *a, uint64_t session_nonce);
/* The nonce a frame of message `id` is signed with: 0 for Hello and HelloRequest, the
 * hello_nonce for HelloAck, the session nonce otherwise. Returns 0 (and sets nothing) when
 * that needs a session and there is none, 1 otherwise. */
int ebp_nonce_for(const ebp_auth *a, uint8_t id, uint64_t *nonce);
/* A whole signed wire frame from this side; returns its length, or 0 if the payload is over
 * 224 bytes, `cap` too small, or the message needs a session that is not there yet. */
size_t ebp_encode_frame_signed(const ebp_auth *a, uint8_t id, uint16_t seq, uint64_t time_us,
                               const uint8_t *payload, uint16_t len, uint8_t *out, size_t cap);
/* The whole receive check of SPEC.md §9.4 on one body, as ebp_decode_body plus: signed, not
 * reflected, the tag, and for session frames time_us after the last accepted one (which it
 * then remembers). */
ebp_status ebp_verify_body(ebp_auth *a, const uint8_t *body, size_t len, ebp_header *h,
                           const uint8_t **payload);

/* 1 for the message ids of 1.1; a frame with another id is discarded and counted. */
int ebp_known_id(uint8_t id);

/* Streaming decoder: push bytes as they arrive. Returns 1 when a delimiter ended a non-empty
 * frame (then *st says how it went and, on EBP_OK, *h and *payload are valid until the next
 * push), 0 otherwise. More than EBP_MAX_COBS bytes before a delimiter is EBP_ERR_OVERLONG.
 * Resynchronises at every delimiter. With an ebp_auth (ebp_decoder_set_auth) every body goes
 * through ebp_verify_body; without one (NULL, the default) through ebp_decode_body. */
typedef struct {
    uint8_t raw[EBP_MAX_COBS];
    uint8_t body[EBP_MAX_COBS];
    size_t len;
    int overlong;
    ebp_auth *auth;
} ebp_decoder;

void ebp_decoder_init(ebp_decoder *d);
void ebp_decoder_set_auth(ebp_decoder *d, ebp_auth *auth);
int ebp_decoder_push(ebp_decoder *d, uint8_t byte, ebp_status *st, ebp_header *h,
                     const uint8_t **payload);

/* Sequence numbers (SPEC.md §3.1): d = (seq - prev) mod 65536. */
typedef enum {
    EBP_SEQ_IN_ORDER = 0, /* d = 1 */
    EBP_SEQ_GAP,          /* 2 <= d <= 32768: *missing = d - 1, prev := seq */
    EBP_SEQ_DUPLICATE,    /* d = 0 */
    EBP_SEQ_OLDER         /* d >= 32769: reordered or replayed, prev stays */
} ebp_seq_step;
ebp_seq_step ebp_sequence_step(uint16_t prev, uint16_t seq, uint16_t *missing);

/* Clock offset (device - host, rounded toward zero) and round trip of a TimePing/TimePong
 * exchange, in µs (SPEC.md §4.6). */
void ebp_time_offset(uint64_t t0, uint64_t t1, uint64_t t2, uint64_t t3, int64_t *offset_us,
                     int64_t *round_trip_us);

/* Payloads. Pack writes the 1.1 layout (returns its length where that varies). Unpack reads a
 * short payload (older minor) as zero-filled and ignores extra bytes (newer minor). */
typedef struct {
    uint32_t device_id, firmware_version, capabilities;
    uint16_t max_rate_hz;
    uint64_t hello_nonce; /* 1.1, authenticated mode: never used before with this key; else 0 */
} ebp_hello;

typedef struct {
    uint32_t host_version, accepted_capabilities;
    uint16_t sample_rate_hz;
    uint16_t stale_after_ms; /* 1.1; 0 from a 1.0 host: assume 50 */
    uint64_t session_nonce;  /* 1.1, authenticated mode; else 0 */
} ebp_hello_ack;

typedef struct {
    int32_t insertion_counts, roll_counts, knob_ud_counts, knob_lr_counts;
    uint16_t buttons, status;
} ebp_rig_sample;

typedef struct {
    uint16_t answers_seq;
    uint8_t flags;
    int32_t depth_um;
    int16_t normal_q15[3];
    uint32_t force_mn;
} ebp_contact;

typedef struct {
    uint64_t host_t0_us, device_rx_us, device_tx_us;
} ebp_time_pong;

typedef struct {
    uint16_t code;
    uint8_t text_len;
    uint8_t text[EBP_ERROR_TEXT_MAX];
} ebp_error;

#define EBP_HELLO_LEN 24
#define EBP_HELLO_ACK_LEN 20
#define EBP_RIG_SAMPLE_LEN 20
#define EBP_CONTACT_LEN 20
#define EBP_HEARTBEAT_LEN 4
#define EBP_TIME_PING_LEN 8
#define EBP_TIME_PONG_LEN 24
#define EBP_ERROR_MAX_LEN (4 + EBP_ERROR_TEXT_MAX)

void ebp_pack_hello(const ebp_hello *m, uint8_t out[EBP_HELLO_LEN]);
void ebp_unpack_hello(const uint8_t *p, uint16_t len, ebp_hello *m);
void ebp_pack_hello_ack(const ebp_hello_ack *m, uint8_t out[EBP_HELLO_ACK_LEN]);
void ebp_unpack_hello_ack(const uint8_t *p, uint16_t len, ebp_hello_ack *m);
void ebp_pack_rig_sample(const ebp_rig_sample *s, uint8_t out[EBP_RIG_SAMPLE_LEN]);
void ebp_unpack_rig_sample(const uint8_t *p, uint16_t len, ebp_rig_sample *s);
void ebp_pack_contact(const ebp_contact *c, uint8_t out[EBP_CONTACT_LEN]);
void ebp_unpack_contact(const uint8_t *p, uint16_t len, ebp_contact *c);
void ebp_pack_heartbeat(uint32_t uptime_ms, uint8_t out[EBP_HEARTBEAT_LEN]);
uint32_t ebp_unpack_heartbeat(const uint8_t *p, uint16_t len);
void ebp_pack_time_ping(uint64_t host_t0_us, uint8_t out[EBP_TIME_PING_LEN]);
uint64_t ebp_unpack_time_ping(const uint8_t *p, uint16_t len);
void ebp_pack_time_pong(const ebp_time_pong *m, uint8_t out[EBP_TIME_PONG_LEN]);
void ebp_unpack_time_pong(const uint8_t *p, uint16_t len, ebp_time_pong *m);
/* text_len is cut to EBP_ERROR_TEXT_MAX; returns the payload length */
uint16_t ebp_pack_error(const ebp_error *m, uint8_t out[EBP_ERROR_MAX_LEN]);
/* EBP_ERR_BAD_PAYLOAD when text_len is over 64 or over the payload */
ebp_status ebp_unpack_error(const uint8_t *p, uint16_t len, ebp_error *m);

#endif
