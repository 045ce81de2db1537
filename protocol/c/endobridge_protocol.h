/* endobridge rig protocol 1.0: reference encoder/decoder in C99 for firmware.
 *
 * Normative description: ../SPEC.md. Test vectors: ../vectors/vectors.json.
 * No allocation, no global state; one ebp_decoder per byte stream.
 */
#ifndef ENDOBRIDGE_PROTOCOL_H
#define ENDOBRIDGE_PROTOCOL_H

#include <stddef.h>
#include <stdint.h>

#define EBP_MAJOR 1
#define EBP_MINOR 0
#define EBP_HEADER_LEN 16
#define EBP_MAX_PAYLOAD 240
#define EBP_MAX_BODY (EBP_HEADER_LEN + EBP_MAX_PAYLOAD + 4)
/* COBS adds one byte per 254 and one at the start; then the 0x00 delimiter */
#define EBP_MAX_FRAME (EBP_MAX_BODY + EBP_MAX_BODY / 254 + 1 + 1)

#define EBP_ID_HELLO 0x01
#define EBP_ID_HELLO_ACK 0x02
#define EBP_ID_RIG_SAMPLE 0x10
#define EBP_ID_CONTACT 0x20
#define EBP_ID_HEARTBEAT 0x30
#define EBP_ID_TIME_PING 0x40
#define EBP_ID_TIME_PONG 0x41
#define EBP_ID_ERROR 0x7F

typedef struct {
    uint8_t major, minor, id, flags;
    uint16_t seq, len;
    uint64_t time_us;
} ebp_header;

typedef enum {
    EBP_OK = 0,
    EBP_ERR_COBS,
    EBP_ERR_TRUNCATED,
    EBP_ERR_CRC,
    EBP_ERR_LENGTH,
    EBP_ERR_VERSION,
    EBP_ERR_OVERLONG
} ebp_status;

/* CRC-32C (Castagnoli): check value 0xE3069283 for "123456789". */
uint32_t ebp_crc32c(const uint8_t *data, size_t len);

/* COBS without the delimiter. encode: out needs len + len / 254 + 1 bytes; returns bytes
 * written. decode: returns 0 and sets *out_len, or -1 for invalid COBS or a full buffer. */
size_t ebp_cobs_encode(const uint8_t *in, size_t len, uint8_t *out);
int ebp_cobs_decode(const uint8_t *in, size_t len, uint8_t *out, size_t cap, size_t *out_len);

/* A whole wire frame (COBS body and delimiter) for a payload; returns its length, or 0 if
 * the payload is too long or `cap` too small. */
size_t ebp_encode_frame(uint8_t id, uint16_t seq, uint64_t time_us, const uint8_t *payload,
                        uint16_t len, uint8_t *out, size_t cap);

/* Check a decoded body (header, payload, CRC). On EBP_OK, *h is filled and *payload points
 * at h->len payload bytes inside `body`. The message id is not checked here: an unknown id
 * is the application's to count and discard. */
ebp_status ebp_decode_body(const uint8_t *body, size_t len, ebp_header *h, const uint8_t **payload);

/* Streaming decoder: push bytes as they arrive. Returns 1 when a delimiter ended a non-empty
 * frame (then *st says how it went and, on EBP_OK, *h and *payload are valid until the next
 * push), 0 otherwise. Resynchronises at every delimiter. */
typedef struct {
    uint8_t raw[EBP_MAX_FRAME];
    uint8_t body[EBP_MAX_FRAME];
    size_t len;
    int overlong;
} ebp_decoder;

void ebp_decoder_init(ebp_decoder *d);
int ebp_decoder_push(ebp_decoder *d, uint8_t byte, ebp_status *st, ebp_header *h,
                     const uint8_t **payload);

/* The two messages of the haptic path. Unpack reads a short payload (older minor) as
 * zero-filled and ignores extra bytes (newer minor). */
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

#define EBP_RIG_SAMPLE_LEN 20
#define EBP_CONTACT_LEN 20

void ebp_pack_rig_sample(const ebp_rig_sample *s, uint8_t out[EBP_RIG_SAMPLE_LEN]);
void ebp_unpack_rig_sample(const uint8_t *p, uint16_t len, ebp_rig_sample *s);
void ebp_pack_contact(const ebp_contact *c, uint8_t out[EBP_CONTACT_LEN]);
void ebp_unpack_contact(const uint8_t *p, uint16_t len, ebp_contact *c);

#endif
