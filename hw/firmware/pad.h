/*
 * The pad's motion model, in integer centidegrees, identical to the Rust
 * `dmpc_hw::pad_model` (the emulator and the simulator use that one):
 *
 * - a command is clamped to +-60 deg and rounded to the nearest 0.5 deg (ties away from
 *   zero): that is the target, and what the ACK reports;
 * - at every 50 Hz servo frame the position moves toward the target by at most
 *   270 cdeg (135 deg/s * 20 ms);
 * - a frame counter restarts at every valid SET_TILT; when it exceeds 25 frames
 *   (500 ms, so levelling starts 500-520 ms after the last command) the target becomes
 *   level.
 */
#ifndef PAD_PAD_H
#define PAD_PAD_H

#include <stdint.h>

#define PAD_LIMIT_CDEG 6000
#define PAD_QUANTUM_CDEG 50
#define PAD_STEP_CDEG 270    /* 135 deg/s at 50 Hz */
#define PAD_WATCHDOG_FRAMES 25 /* 500 ms at 50 Hz */

typedef struct {
    int16_t target[2];   /* pitch, roll */
    int16_t position[2]; /* what the servos show */
    uint8_t frames_since_command;
} pad_t;

int16_t pad_quantise(int16_t command_cdeg);
void pad_init(pad_t *pad);
/* A valid SET_TILT: sets the (clamped, quantised) target and feeds the watchdog. */
void pad_command(pad_t *pad, int16_t pitch_cdeg, int16_t roll_cdeg);
/* NEUTRAL: target level now. */
void pad_neutral(pad_t *pad);
/* One 20 ms servo frame: watchdog, then one rate-limited step. */
void pad_frame(pad_t *pad);

#endif
