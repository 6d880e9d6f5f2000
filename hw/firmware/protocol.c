#include "protocol.h"

#include <string.h>

uint16_t crc16_ccitt_false(const uint8_t *data, uint8_t len) {
    uint16_t crc = 0xFFFF;
    for (uint8_t i = 0; i < len; i++) {
        crc ^= (uint16_t)data[i] << 8;
        for (uint8_t bit = 0; bit < 8; bit++)
            crc = (crc & 0x8000) ? (uint16_t)((crc << 1) ^ 0x1021) : (uint16_t)(crc << 1);
    }
    return crc;
}

static void drop(decoder_t *d, uint8_t count) {
    memmove(d->buf, d->buf + count, d->n - count);
    d->n -= count;
}

void decoder_push(decoder_t *d, uint8_t byte, decode_handler_t handler) {
    d->buf[d->n++] = byte;
    for (;;) {
        if (d->n == 0) return;
        if (d->buf[0] != PROTO_PREAMBLE0) { drop(d, 1); continue; }
        if (d->n < 2) return;
        if (d->buf[1] != PROTO_PREAMBLE1) { drop(d, 1); continue; }
        if (d->n < 5) return;
        uint8_t len = d->buf[4];
        if (len > PROTO_MAX_PAYLOAD) {
            handler(DECODE_BAD_LEN, d->buf + 2);
            drop(d, 1);
            continue;
        }
        uint8_t total = (uint8_t)(7 + len);
        if (d->n < total) return;
        uint16_t crc = crc16_ccitt_false(d->buf + 2, (uint8_t)(3 + len));
        uint16_t got = (uint16_t)d->buf[5 + len] | ((uint16_t)d->buf[6 + len] << 8);
        if (crc == got) {
            handler(DECODE_FRAME, d->buf + 2);
            drop(d, total);
        } else {
            handler(DECODE_BAD_CRC, d->buf + 2);
            drop(d, 1);
        }
    }
}

uint8_t frame_encode(uint8_t type, uint8_t seq, const uint8_t *payload, uint8_t len,
                     uint8_t *out) {
    out[0] = PROTO_PREAMBLE0;
    out[1] = PROTO_PREAMBLE1;
    out[2] = type;
    out[3] = seq;
    out[4] = len;
    memcpy(out + 5, payload, len);
    uint16_t crc = crc16_ccitt_false(out + 2, (uint8_t)(3 + len));
    out[5 + len] = (uint8_t)crc;
    out[6 + len] = (uint8_t)(crc >> 8);
    return (uint8_t)(7 + len);
}
