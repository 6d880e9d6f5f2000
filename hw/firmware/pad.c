#include "pad.h"

int16_t pad_quantise(int16_t command_cdeg) {
    int16_t c = command_cdeg;
    if (c > PAD_LIMIT_CDEG) c = PAD_LIMIT_CDEG;
    if (c < -PAD_LIMIT_CDEG) c = -PAD_LIMIT_CDEG;
    const int16_t half = PAD_QUANTUM_CDEG / 2;
    if (c >= 0) return (int16_t)(((c + half) / PAD_QUANTUM_CDEG) * PAD_QUANTUM_CDEG);
    return (int16_t)(-(((-c + half) / PAD_QUANTUM_CDEG) * PAD_QUANTUM_CDEG));
}

void pad_init(pad_t *pad) {
    pad->target[0] = pad->target[1] = 0;
    pad->position[0] = pad->position[1] = 0;
    pad->frames_since_command = PAD_WATCHDOG_FRAMES + 1;
}

void pad_command(pad_t *pad, int16_t pitch_cdeg, int16_t roll_cdeg) {
    pad->target[0] = pad_quantise(pitch_cdeg);
    pad->target[1] = pad_quantise(roll_cdeg);
    pad->frames_since_command = 0;
}

void pad_neutral(pad_t *pad) {
    pad->target[0] = pad->target[1] = 0;
}

void pad_frame(pad_t *pad) {
    if (pad->frames_since_command <= PAD_WATCHDOG_FRAMES) pad->frames_since_command++;
    if (pad->frames_since_command > PAD_WATCHDOG_FRAMES) pad_neutral(pad);
    for (uint8_t axis = 0; axis < 2; axis++) {
        int16_t delta = (int16_t)(pad->target[axis] - pad->position[axis]);
        if (delta > PAD_STEP_CDEG) delta = PAD_STEP_CDEG;
        if (delta < -PAD_STEP_CDEG) delta = -PAD_STEP_CDEG;
        pad->position[axis] = (int16_t)(pad->position[axis] + delta);
    }
}
