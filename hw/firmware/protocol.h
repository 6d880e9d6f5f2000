/*
 * Tilting-pad serial protocol (MODEL.md §11), shared by the firmware's decoder and
 * replies. Every frame, both directions:
 *
 *   0xAA 0x55 | type u8 | seq u8 | len u8 | payload (len bytes) | crc16 LE
 *
 * crc16 = CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, no xor-out) over
 * type, seq, len and payload. Replies carry the request's seq in their header; ACK and
 * NACK repeat it as their first payload byte.
 */
#ifndef PAD_PROTOCOL_H
#define PAD_PROTOCOL_H

#include <stdint.h>

#define PROTO_PREAMBLE0 0xAA
#define PROTO_PREAMBLE1 0x55
#define PROTO_VERSION 1
#define FIRMWARE_VERSION 0x0100 /* 1.0 */

#define MSG_SET_TILT 0x01
#define MSG_PING 0x02
#define MSG_NEUTRAL 0x03
#define MSG_ACK 0x81
#define MSG_NACK 0x82
#define MSG_PONG 0x83

#define NACK_BAD_CRC 1
#define NACK_BAD_LENGTH 2
#define NACK_UNKNOWN_TYPE 3
#define NACK_OUT_OF_RANGE 4

/* Largest payload either side ever sends; a longer len field is a bad length. */
#define PROTO_MAX_PAYLOAD 8
/* preamble (2) + type, seq, len (3) + payload + crc (2) */
#define PROTO_MAX_FRAME (7 + PROTO_MAX_PAYLOAD)

/* The angle that means "no valid number" (a NaN on the host): NACK 4. */
#define PROTO_ANGLE_INVALID INT16_MIN

uint16_t crc16_ccitt_false(const uint8_t *data, uint8_t len);

typedef enum {
    DECODE_FRAME,   /* a whole frame with a good CRC */
    DECODE_BAD_CRC, /* a whole frame whose CRC does not match */
    DECODE_BAD_LEN, /* a header whose len exceeds PROTO_MAX_PAYLOAD */
} decode_event_t;

/* body points at type, seq, len, payload (the CRC-covered bytes). */
typedef void (*decode_handler_t)(decode_event_t event, const uint8_t *body);

typedef struct {
    uint8_t buf[PROTO_MAX_FRAME];
    uint8_t n;
} decoder_t;

/* Streaming decoder: after a failure it drops one byte and rescans what it holds, so a
 * real frame that began inside garbage is still found. */
void decoder_push(decoder_t *d, uint8_t byte, decode_handler_t handler);

/* Writes a whole frame into out (at least PROTO_MAX_FRAME bytes); returns its length. */
uint8_t frame_encode(uint8_t type, uint8_t seq, const uint8_t *payload, uint8_t len,
                     uint8_t *out);

#endif
