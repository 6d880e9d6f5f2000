/*
 * Servo calibration of the tilting pad: the only constants to change when the linkage
 * or a servo is replaced. Measure each centre with the pad level (a spirit level on the
 * top plate) and the gain from a known tilt (an inclinometer at, say, 30 degrees).
 *
 * Each axis is driven by two servos on opposite sides of the pad, so the second servo of
 * an axis turns the opposite way: pulse = centre + sign * gain * angle.
 */
#ifndef PAD_CALIBRATION_H
#define PAD_CALIBRATION_H

/* Pulse width at level, microseconds, per servo. */
#define CAL_PITCH_A_CENTRE_US 1500
#define CAL_PITCH_B_CENTRE_US 1500
#define CAL_ROLL_A_CENTRE_US 1500
#define CAL_ROLL_B_CENTRE_US 1500

/* Pulse-width change per degree of pad tilt, in tenths of a microsecond per degree
 * (100 = 10.0 us/deg, so +-60 deg spans +-600 us about the centre). */
#define CAL_GAIN_TENTH_US_PER_DEG 100

/* Direction of each servo: +1 or -1. The B servo of an axis is the mirror of its A. */
#define CAL_PITCH_A_SIGN (+1)
#define CAL_PITCH_B_SIGN (-1)
#define CAL_ROLL_A_SIGN (+1)
#define CAL_ROLL_B_SIGN (-1)

/* Hard limits of any pulse, microseconds (the servos' mechanical end stops). */
#define CAL_PULSE_MIN_US 800
#define CAL_PULSE_MAX_US 2200

#endif
