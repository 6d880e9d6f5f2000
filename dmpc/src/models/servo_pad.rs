//! The tilting pad's motion (MODEL.md §2.3), in integer centidegrees, exactly as the firmware
//! computes it (`hw/firmware/pad.c`). The hardware crate's emulator and pad driver use
//! this module, and so does the simulator when `pad.servo_frames` is set, so all three
//! move the pad the same way. [`TiltingPad`](super::TiltingPad) is the continuous
//! idealisation of the same pad (the paper's kinematic model).
//!
//! * **Command.** An angle is clamped to ±60° (±6000 cdeg) and rounded to the nearest
//!   0.5° (50 cdeg), ties away from zero: that is the *target*, which the ACK reports.
//! * **Rate limit.** The servos are refreshed at 50 Hz; at every 20 ms frame each axis
//!   moves toward its target by at most 270 cdeg (135°/s · 20 ms), so a slew of Δ takes
//!   ⌈Δ / 2.7°⌉ frames and every rest position lies on the 0.5° grid.
//! * **Watchdog.** A frame counter restarts at every valid SET_TILT; once it exceeds 25
//!   frames the target becomes level, so levelling starts 500-520 ms after the last
//!   command (20 ms frame granularity, never earlier than 500 ms).
//! * **Tilt angle.** `φ_tilt = arccos(cos α cos β)` ([`TiltingPad::tilt_rad`](super::TiltingPad::tilt_rad)).

use std::time::Duration;

/// An angle that is NaN or infinite.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error("{name} must be a finite angle in radians, got {value}")]
pub struct NonFiniteAngle {
    /// Which angle.
    pub name: &'static str,
    /// Its value.
    pub value: f64,
}

/// Range of either axis, centidegrees (±60°).
pub const LIMIT_CDEG: i16 = 6000;
/// Command resolution, centidegrees (0.5°).
pub const QUANTUM_CDEG: i16 = 50;
/// Largest move per servo frame, centidegrees (135°/s at 50 Hz).
pub const STEP_CDEG: i16 = 270;
/// Servo frame period (50 Hz).
pub const FRAME_PERIOD: Duration = Duration::from_millis(20);
/// Frames without a valid SET_TILT after which the pad levels (500 ms).
pub const WATCHDOG_FRAMES: u8 = 25;

/// Clamps a command to ±60° and rounds it to the 0.5° grid, ties away from zero (the
/// firmware's `pad_quantise`).
///
/// ```
/// use dmpc::models::servo_pad::quantise_cdeg;
/// assert_eq!(quantise_cdeg(1224), 1200);
/// assert_eq!(quantise_cdeg(1225), 1250);
/// assert_eq!(quantise_cdeg(-1225), -1250);
/// assert_eq!(quantise_cdeg(i16::MAX), 6000);
/// ```
#[must_use]
pub fn quantise_cdeg(command_cdeg: i16) -> i16 {
    let c = command_cdeg.clamp(-LIMIT_CDEG, LIMIT_CDEG);
    let half = QUANTUM_CDEG / 2;
    if c >= 0 {
        (c + half) / QUANTUM_CDEG * QUANTUM_CDEG
    } else {
        -((-c + half) / QUANTUM_CDEG * QUANTUM_CDEG)
    }
}

/// The host's conversion of an angle in radians to the command it sends: clamped to
/// ±60° and rounded to the 0.5° grid (ties, to within a micro-degree, away from zero)
/// in floating point, so the
/// result is always within the pad's limits and the pad applies it unchanged.
///
/// # Errors
/// [`NonFiniteAngle`] for NaN or ±∞ (`name` says which argument).
///
/// ```
/// use dmpc::models::servo_pad::command_cdeg;
/// assert_eq!(command_cdeg(0.1, "pitch").unwrap(), 550); // 5.73° → 5.5°
/// assert_eq!(command_cdeg(-3.0, "pitch").unwrap(), -6000);
/// assert!(command_cdeg(f64::NAN, "roll").is_err());
/// ```
pub fn command_cdeg(angle_rad: f64, name: &'static str) -> Result<i16, NonFiniteAngle> {
    if !angle_rad.is_finite() {
        return Err(NonFiniteAngle {
            name,
            value: angle_rad,
        });
    }
    let limit_deg = f64::from(LIMIT_CDEG) / 100.0;
    // Snapped to a micro-degree first, so that a tie in degrees (say -57.75°) that the
    // radian round trip moved by an ulp still rounds away from zero, as on the pad.
    let deg = (angle_rad.to_degrees() * 1e6).round() / 1e6;
    let steps = (deg.clamp(-limit_deg, limit_deg) * 100.0 / f64::from(QUANTUM_CDEG)).round();
    // |steps| ≤ 120, so the cast is exact.
    Ok(steps as i16 * QUANTUM_CDEG)
}

/// Centidegrees to radians.
#[must_use]
pub fn cdeg_to_rad(cdeg: i16) -> f64 {
    (f64::from(cdeg) / 100.0).to_radians()
}

/// The tilt angle `φ_tilt = arccos(cos α cos β)` of a pitch α and roll β, radians.
#[must_use]
pub fn tilt_rad(pitch_rad: f64, roll_rad: f64) -> f64 {
    super::TiltingPad::tilt_rad([pitch_rad, roll_rad])
}

/// The pad's state: target, position and watchdog, advanced in whole servo frames.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ServoPad {
    target: [i16; 2],
    position: [i16; 2],
    frames_since_command: u8,
    /// Time since the last frame, below [`FRAME_PERIOD`].
    phase: Duration,
}

impl Default for ServoPad {
    fn default() -> Self {
        Self::new()
    }
}

impl ServoPad {
    /// A level pad at rest, watchdog expired (as after power-up).
    ///
    /// ```
    /// let pad = dmpc::models::servo_pad::ServoPad::new();
    /// assert_eq!(pad.position_cdeg(), [0, 0]);
    /// ```
    #[must_use]
    pub fn new() -> Self {
        Self {
            target: [0, 0],
            position: [0, 0],
            frames_since_command: WATCHDOG_FRAMES + 1,
            phase: Duration::ZERO,
        }
    }

    /// A valid SET_TILT: sets the clamped, quantised target, feeds the watchdog and
    /// returns the target `[pitch, roll]` (what the ACK reports).
    pub fn command_cdeg(&mut self, pitch_cdeg: i16, roll_cdeg: i16) -> [i16; 2] {
        self.target = [quantise_cdeg(pitch_cdeg), quantise_cdeg(roll_cdeg)];
        self.frames_since_command = 0;
        self.target
    }

    /// SET_TILT from radians, through the host's conversion ([`command_cdeg`]); returns
    /// the target in radians.
    ///
    /// # Errors
    /// [`NonFiniteAngle`] for NaN or ±∞.
    pub fn command_rad(
        &mut self,
        pitch_rad: f64,
        roll_rad: f64,
    ) -> Result<[f64; 2], NonFiniteAngle> {
        let p = command_cdeg(pitch_rad, "pitch")?;
        let r = command_cdeg(roll_rad, "roll")?;
        let [p, r] = self.command_cdeg(p, r);
        Ok([cdeg_to_rad(p), cdeg_to_rad(r)])
    }

    /// NEUTRAL: the target becomes level now (the watchdog is left as it is).
    pub fn neutral(&mut self) -> [i16; 2] {
        self.target = [0, 0];
        self.target
    }

    /// One 20 ms servo frame: the watchdog, then one rate-limited step per axis.
    pub fn frame(&mut self) {
        if self.frames_since_command <= WATCHDOG_FRAMES {
            self.frames_since_command += 1;
        }
        if self.frames_since_command > WATCHDOG_FRAMES {
            self.target = [0, 0];
        }
        for axis in 0..2 {
            let delta = (self.target[axis] - self.position[axis]).clamp(-STEP_CDEG, STEP_CDEG);
            self.position[axis] += delta;
        }
    }

    /// Advances time by `dt`, running every servo frame that falls due (frames happen at
    /// whole multiples of [`FRAME_PERIOD`] since the model was made). Returns how many.
    pub fn advance(&mut self, dt: Duration) -> u32 {
        let mut frames = 0;
        self.phase += dt;
        while self.phase >= FRAME_PERIOD {
            self.phase -= FRAME_PERIOD;
            self.frame();
            frames += 1;
        }
        frames
    }

    /// [`advance`](Self::advance) by `dt_secs` seconds (a negative or non-finite step
    /// does nothing).
    pub fn advance_secs(&mut self, dt_secs: f64) -> u32 {
        Duration::try_from_secs_f64(dt_secs).map_or(0, |dt| self.advance(dt))
    }

    /// Where the pad is `[pitch, roll]`, centidegrees.
    #[must_use]
    pub fn position_cdeg(&self) -> [i16; 2] {
        self.position
    }

    /// Where the pad is going `[pitch, roll]`, centidegrees.
    #[must_use]
    pub fn target_cdeg(&self) -> [i16; 2] {
        self.target
    }

    /// Where the pad is `[pitch α, roll β]`, radians.
    #[must_use]
    pub fn position_rad(&self) -> [f64; 2] {
        self.position.map(cdeg_to_rad)
    }

    /// The pad's tilt angle `arccos(cos α cos β)`, radians.
    #[must_use]
    pub fn tilt_rad(&self) -> f64 {
        let [p, r] = self.position_rad();
        tilt_rad(p, r)
    }

    /// Whether a SET_TILT is being held (the watchdog has not expired).
    #[must_use]
    pub fn holding(&self) -> bool {
        self.frames_since_command <= WATCHDOG_FRAMES
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantisation_and_clamping() {
        assert_eq!(quantise_cdeg(0), 0);
        assert_eq!(quantise_cdeg(24), 0);
        assert_eq!(quantise_cdeg(25), 50);
        assert_eq!(quantise_cdeg(-25), -50);
        assert_eq!(quantise_cdeg(-24), 0);
        assert_eq!(quantise_cdeg(5975), 6000);
        assert_eq!(quantise_cdeg(6001), 6000);
        assert_eq!(quantise_cdeg(i16::MIN), -6000);
        for c in i16::MIN..=i16::MAX {
            let q = quantise_cdeg(c);
            assert!(q.abs() <= LIMIT_CDEG && q % QUANTUM_CDEG == 0, "{c} -> {q}");
            if i32::from(c).abs() <= i32::from(LIMIT_CDEG) {
                assert!((q - c).abs() <= QUANTUM_CDEG / 2, "{c} -> {q}");
            }
        }
    }

    #[test]
    fn host_conversion_agrees_with_the_pad_on_whole_centidegrees() {
        for c in -7000i16..=7000 {
            let rad = (f64::from(c) / 100.0).to_radians();
            assert_eq!(command_cdeg(rad, "pitch").unwrap(), quantise_cdeg(c), "{c}");
        }
        assert_eq!(command_cdeg(f64::INFINITY, "pitch").ok(), None);
        assert_eq!(command_cdeg(1e300, "pitch").unwrap(), 6000);
        assert_eq!(command_cdeg(-1e-300, "pitch").unwrap(), 0);
    }

    #[test]
    fn rate_limit_and_watchdog_timing() {
        let mut pad = ServoPad::new();
        assert_eq!(pad.command_cdeg(4012, -9000), [4000, -6000]);
        // 40° at 2.7° per frame: 14 full steps (37.8°) and a last one of 2.2°.
        for k in 1..=14 {
            pad.frame();
            assert_eq!(pad.position_cdeg()[0], 270 * k);
        }
        pad.frame();
        assert_eq!(pad.position_cdeg()[0], 4000);
        // Roll needs ⌈60 / 2.7⌉ = 23 frames.
        assert_eq!(pad.position_cdeg()[1], -270 * 15);
        for _ in 16..=22 {
            pad.frame();
        }
        assert_eq!(pad.position_cdeg()[1], -5940);
        pad.frame(); // frame 23
        assert_eq!(pad.position_cdeg()[1], -6000);
        assert!(pad.holding());
        pad.frame();
        pad.frame(); // frame 25: still held (500 ms)
        assert_eq!(pad.target_cdeg(), [4000, -6000]);
        assert_eq!(pad.position_cdeg(), [4000, -6000]);
        pad.frame(); // frame 26: watchdog, first step back
        assert!(!pad.holding());
        assert_eq!(pad.target_cdeg(), [0, 0]);
        assert_eq!(pad.position_cdeg(), [4000 - 270, -6000 + 270]);
    }

    #[test]
    fn advance_counts_whole_frames() {
        let mut pad = ServoPad::new();
        pad.command_cdeg(1000, 0);
        assert_eq!(pad.advance(Duration::from_millis(19)), 0);
        assert_eq!(pad.advance(Duration::from_millis(1)), 1);
        assert_eq!(pad.position_cdeg(), [270, 0]);
        assert_eq!(pad.advance_secs(0.0599), 2);
        assert_eq!(pad.advance_secs(f64::NAN), 0);
        assert_eq!(pad.advance_secs(-1.0), 0);
        assert_eq!(pad.position_cdeg(), [810, 0]);
        let before = pad.clone();
        assert_eq!(pad.advance_secs(5e-5), 0);
        assert_eq!(pad.position_cdeg(), before.position_cdeg());
        // The slew rate seen from outside: 135°/s.
        let mut pad = ServoPad::new();
        pad.command_cdeg(6000, 0);
        pad.advance(Duration::from_millis(200));
        assert_eq!(pad.position_cdeg()[0], 2700);
        assert!((pad.position_rad()[0] - 27f64.to_radians()).abs() < 1e-12);
        assert!((pad.tilt_rad() - 27f64.to_radians()).abs() < 1e-12);
    }

    #[test]
    fn constants_are_the_continuous_pads_defaults() {
        let pad = super::super::TiltingPad::default();
        assert!((cdeg_to_rad(LIMIT_CDEG) - pad.range_rad).abs() < 1e-15);
        assert!((cdeg_to_rad(QUANTUM_CDEG) - pad.resolution_rad).abs() < 1e-15);
        let step_rad = pad.max_rate_rad_s * FRAME_PERIOD.as_secs_f64();
        assert!((cdeg_to_rad(STEP_CDEG) - step_rad).abs() < 1e-15);
    }

    #[test]
    fn tilt_angle_combines_both_axes() {
        let (a, b) = (0.3f64, 0.4f64);
        let t = tilt_rad(a, b);
        assert!((t.cos() - a.cos() * b.cos()).abs() < 1e-15);
        assert!((tilt_rad(0.25, 0.0) - 0.25).abs() < 1e-15);
    }
}
