/*
 * Tilting-pad firmware for an Arduino Uno (ATmega328P, 16 MHz).
 *
 * Pin map (Arduino names):
 *   D9  (PB1, OC1A)  pitch servo A   Timer1 hardware PWM
 *   D10 (PB2, OC1B)  roll servo A    Timer1 hardware PWM
 *   D5  (PD5)        pitch servo B   software-timed compare (Timer2 tick + TCNT1)
 *   D6  (PD6)        roll servo B    software-timed compare (Timer2 tick + TCNT1)
 *   D13 (PB5)        LED: on while a SET_TILT is being held (watchdog not expired)
 *   D0/D1            UART 115200 8N1 to the host (the Uno's USB bridge)
 *
 * Timer1 runs fast PWM mode 14 at clk/8 (0.5 us per tick) with TOP = ICR1 = 39999: a
 * 20 ms frame whose A pulses the compare units produce in hardware at the frame start.
 * The B pulses start 10 ms into the frame. Timer2 raises a 100 us tick; when a B edge
 * is less than 120 us away the tick handler spins on TCNT1 (the same 0.5 us clock) and
 * toggles the pin on the exact tick, with interrupts off for at most ~120 us, which the
 * UART's two-byte receive buffer absorbs at 115200 baud (87 us per byte). The new
 * widths of all four servos are latched at the B rise, when every A pulse is over.
 *
 * The main loop drains the interrupt-driven receive ring, decodes frames, replies
 * through an interrupt-driven transmit ring, and at every frame start runs one step of
 * the pad model (pad.h) and loads the next pulse widths. The hardware watchdog resets
 * the MCU if the loop ever stalls for 250 ms.
 */
#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/sleep.h>
#include <avr/wdt.h>
#include <stdint.h>

#include "calibration.h"
#include "pad.h"
#include "protocol.h"

#define TICKS_PER_US 2
#define FRAME_TICKS 40000u          /* 20 ms */
#define SW_RISE_TICKS 20000u        /* B pulses start 10 ms into the frame */
#define SW_WINDOW_TICKS 240         /* 120 us: the tick period plus latency */
#define PIN_PITCH_B PD5
#define PIN_ROLL_B PD6

/* ---- UART: 64-byte rings both ways ---- */
#define RING 64
static volatile uint8_t rx_ring[RING], rx_head, rx_tail;
static volatile uint8_t tx_ring[RING], tx_head, tx_tail;

ISR(USART_RX_vect) {
    uint8_t status = UCSR0A;
    uint8_t byte = UDR0;
    if (status & ((1 << FE0) | (1 << DOR0))) byte ^= 0xFF; /* keep the count; CRC fails */
    uint8_t next = (uint8_t)((rx_head + 1) & (RING - 1));
    if (next != rx_tail) {
        rx_ring[rx_head] = byte;
        rx_head = next;
    }
}

ISR(USART_UDRE_vect) {
    if (tx_head != tx_tail) {
        UDR0 = tx_ring[tx_tail];
        tx_tail = (uint8_t)((tx_tail + 1) & (RING - 1));
    } else {
        UCSR0B &= (uint8_t)~(1 << UDRIE0);
    }
}

static void uart_init(void) {
    UCSR0A = (1 << U2X0);
    UBRR0 = 16; /* 16 MHz / (8 * 17) = 117647 baud, +2.1 % (what Arduino uses) */
    UCSR0C = (1 << UCSZ01) | (1 << UCSZ00);
    UCSR0B = (1 << RXEN0) | (1 << TXEN0) | (1 << RXCIE0);
}

static void uart_write(const uint8_t *data, uint8_t len) {
    for (uint8_t i = 0; i < len; i++) {
        uint8_t next = (uint8_t)((tx_head + 1) & (RING - 1));
        while (next == tx_tail) wdt_reset(); /* ring full: the UDRE interrupt drains it */
        tx_ring[tx_head] = data[i];
        tx_head = next;
        UCSR0B |= (1 << UDRIE0);
    }
}

static uint8_t uart_read(uint8_t *byte) {
    if (rx_head == rx_tail) return 0;
    *byte = rx_ring[rx_tail];
    rx_tail = (uint8_t)((rx_tail + 1) & (RING - 1));
    return 1;
}

/* ---- servos ---- */
#define SW_MASK ((1 << PIN_PITCH_B) | (1 << PIN_ROLL_B))
static volatile uint8_t frame_flag;
/* Written by the main loop, latched at the B rise (10 ms into the frame, after every A
 * pulse has ended): OCR1A, OCR1B, then the pitch B and roll B widths, in ticks. */
static volatile uint16_t next_ticks[4];
static volatile uint8_t led_next;
static uint16_t sw_fall[2];
static uint8_t sw_pending; /* bit 0: rise, bit 1: pitch B fall, bit 2: roll B fall */

ISR(TIMER1_OVF_vect) {
    frame_flag = 1;
    PORTD &= (uint8_t)~SW_MASK;
    sw_pending = 0x07;
}

ISR(TIMER2_COMPA_vect) {
    while (sw_pending) {
        uint16_t when;
        uint8_t toggle = 0, done = 0;
        if (sw_pending & 0x01) {
            when = SW_RISE_TICKS;
            toggle = SW_MASK;
            done = 0x01;
        } else {
            when = 0xFFFF;
            if ((sw_pending & 0x02) && sw_fall[0] < when) when = sw_fall[0];
            if ((sw_pending & 0x04) && sw_fall[1] < when) when = sw_fall[1];
            if ((sw_pending & 0x02) && sw_fall[0] == when) {
                toggle |= (1 << PIN_PITCH_B);
                done |= 0x02;
            }
            if ((sw_pending & 0x04) && sw_fall[1] == when) {
                toggle |= (1 << PIN_ROLL_B);
                done |= 0x04;
            }
        }
        if ((int32_t)when - (int32_t)TCNT1 > SW_WINDOW_TICKS) return;
        while (TCNT1 < when) {
        }
        PIND = toggle; /* writing ones to PINx toggles: same latency for rise and fall */
        sw_pending &= (uint8_t)~done;
        if (done & 0x01) {
            /* The A compares have passed for this frame; the double-buffered OCR1x take
             * the new values at the next frame start. */
            OCR1A = next_ticks[0] - 1; /* fast PWM holds OC1x high OCR1x + 1 ticks */
            OCR1B = next_ticks[1] - 1;
            sw_fall[0] = (uint16_t)(SW_RISE_TICKS + next_ticks[2]);
            sw_fall[1] = (uint16_t)(SW_RISE_TICKS + next_ticks[3]);
            /* PORTB is written only here, while OC1A/OC1B are low (simavr lets a PORTB
             * write override the compare outputs; the chip does not). */
            if (led_next) PORTB |= (1 << PB5);
            else PORTB &= (uint8_t)~(1 << PB5);
        }
    }
}

/* Pulse length in timer ticks for a servo at `angle_cdeg` of its axis. */
static uint16_t pulse_ticks(int16_t centre_us, int8_t sign, int16_t angle_cdeg) {
    /* ticks = 2 * centre + sign * angle[cdeg] * gain[0.1 us/deg] * 2 / 1000, rounded */
    int32_t offset = (int32_t)angle_cdeg * CAL_GAIN_TENTH_US_PER_DEG * TICKS_PER_US;
    offset = offset >= 0 ? (offset + 500) / 1000 : -((-offset + 500) / 1000);
    int32_t ticks = (int32_t)centre_us * TICKS_PER_US + sign * offset;
    if (ticks < (int32_t)CAL_PULSE_MIN_US * TICKS_PER_US) ticks = CAL_PULSE_MIN_US * TICKS_PER_US;
    if (ticks > (int32_t)CAL_PULSE_MAX_US * TICKS_PER_US) ticks = CAL_PULSE_MAX_US * TICKS_PER_US;
    return (uint16_t)ticks;
}

static void servos_load(const pad_t *pad) {
    uint16_t ticks[4] = {
        pulse_ticks(CAL_PITCH_A_CENTRE_US, CAL_PITCH_A_SIGN, pad->position[0]),
        pulse_ticks(CAL_ROLL_A_CENTRE_US, CAL_ROLL_A_SIGN, pad->position[1]),
        pulse_ticks(CAL_PITCH_B_CENTRE_US, CAL_PITCH_B_SIGN, pad->position[0]),
        pulse_ticks(CAL_ROLL_B_CENTRE_US, CAL_ROLL_B_SIGN, pad->position[1]),
    };
    cli();
    for (uint8_t i = 0; i < 4; i++) next_ticks[i] = ticks[i];
    sei();
}

static void timers_init(void) {
    DDRB |= (1 << PB1) | (1 << PB2) | (1 << PB5);
    DDRD |= (1 << PIN_PITCH_B) | (1 << PIN_ROLL_B);
    OCR1A = next_ticks[0] - 1;
    OCR1B = next_ticks[1] - 1;
    ICR1 = FRAME_TICKS - 1;
    TCCR1A = (1 << COM1A1) | (1 << COM1B1) | (1 << WGM11);
    TCCR1B = (1 << WGM13) | (1 << WGM12) | (1 << CS11);
    TIMSK1 = (1 << TOIE1);
    OCR2A = 199; /* 200 ticks at clk/8: 100 us */
    TCCR2A = (1 << WGM21);
    TCCR2B = (1 << CS21);
    TIMSK2 = (1 << OCIE2A);
}

/* ---- protocol ---- */
static pad_t pad;
static decoder_t decoder;

static void put_i16(uint8_t *out, int16_t v) {
    out[0] = (uint8_t)v;
    out[1] = (uint8_t)((uint16_t)v >> 8);
}

static void reply(uint8_t type, uint8_t seq, const uint8_t *payload, uint8_t len) {
    uint8_t frame[PROTO_MAX_FRAME];
    uint8_t n = frame_encode(type, seq, payload, len, frame);
    uart_write(frame, n);
}

static void nack(uint8_t seq, uint8_t error) {
    uint8_t payload[2] = {seq, error};
    reply(MSG_NACK, seq, payload, 2);
}

static void ack(uint8_t seq) {
    uint8_t payload[5];
    payload[0] = seq;
    put_i16(payload + 1, pad.target[0]);
    put_i16(payload + 3, pad.target[1]);
    reply(MSG_ACK, seq, payload, 5);
}

static void on_frame(decode_event_t event, const uint8_t *body) {
    uint8_t type = body[0], seq = body[1], len = body[2];
    const uint8_t *payload = body + 3;
    if (event == DECODE_BAD_CRC) { nack(seq, NACK_BAD_CRC); return; }
    if (event == DECODE_BAD_LEN) { nack(seq, NACK_BAD_LENGTH); return; }
    switch (type) {
    case MSG_SET_TILT: {
        if (len != 4) { nack(seq, NACK_BAD_LENGTH); return; }
        int16_t pitch = (int16_t)((uint16_t)payload[0] | ((uint16_t)payload[1] << 8));
        int16_t roll = (int16_t)((uint16_t)payload[2] | ((uint16_t)payload[3] << 8));
        if (pitch == PROTO_ANGLE_INVALID || roll == PROTO_ANGLE_INVALID) {
            nack(seq, NACK_OUT_OF_RANGE);
            return;
        }
        pad_command(&pad, pitch, roll);
        ack(seq);
        return;
    }
    case MSG_PING: {
        if (len != 0) { nack(seq, NACK_BAD_LENGTH); return; }
        uint8_t pong[3] = {PROTO_VERSION, (uint8_t)FIRMWARE_VERSION,
                           (uint8_t)(FIRMWARE_VERSION >> 8)};
        reply(MSG_PONG, seq, pong, 3);
        return;
    }
    case MSG_NEUTRAL:
        if (len != 0) { nack(seq, NACK_BAD_LENGTH); return; }
        pad_neutral(&pad);
        ack(seq);
        return;
    default:
        nack(seq, NACK_UNKNOWN_TYPE);
        return;
    }
}

int main(void) {
    MCUSR = 0;
    wdt_enable(WDTO_250MS);
    pad_init(&pad);
    servos_load(&pad);
    uart_init();
    timers_init();
    set_sleep_mode(SLEEP_MODE_IDLE);
    sei();
    for (;;) {
        wdt_reset();
        uint8_t byte;
        while (uart_read(&byte)) decoder_push(&decoder, byte, on_frame);
        if (frame_flag) {
            frame_flag = 0;
            pad_frame(&pad);
            servos_load(&pad);
            led_next = pad.frames_since_command <= PAD_WATCHDOG_FRAMES;
        }
        cli();
        if (rx_head == rx_tail && !frame_flag) {
            sleep_enable();
            sei();
            sleep_cpu();
            sleep_disable();
        }
        sei();
    }
}
