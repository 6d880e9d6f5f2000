//! The Crazyflie 2.1 link: the multirotor's input of MODEL.md §2.1, `u = [φ_c, θ_c, T]` (roll
//! and pitch commands in radians, mass-normalised collective thrust in m/s²) plus a yaw
//! rate, sent as the commander's legacy roll/pitch/yaw-rate/thrust setpoint
//! (`roll°, pitch°, yaw rate °/s, thrust u16`).
//!
//! [`Crazyflie`] wraps any [`CrazyflieLink`]: it clamps the attitude to the model's
//! limits, maps thrust through a documented [`ThrustMap`], refuses to send before
//! [`arm`](Crazyflie::arm) (which sends the one zero-thrust setpoint that unlocks the
//! commander), and latches an [`emergency_stop`](Crazyflie::emergency_stop). The
//! Crazyflie's commander levels the vehicle 500 ms after the last setpoint and stops the
//! motors after 2 s, so a host that dies leaves a falling, not a flying, vehicle: fly over
//! a net. [`MockCrazyflie`] records what would be sent; the real link through
//! crazyflie-lib is behind the `crazyflie` feature ([`CrazyflieLibLink`]).

use crate::error::HwError;

/// Gravity, m/s² (MODEL.md §2.1).
const G: f64 = 9.81;

/// One legacy commander setpoint, in the commander's units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RpytSetpoint {
    /// Roll, degrees.
    pub roll_deg: f32,
    /// Pitch, degrees (as the model's θ; the link library applies the Crazyflie's sign).
    pub pitch_deg: f32,
    /// Yaw rate, degrees per second.
    pub yaw_rate_deg_s: f32,
    /// Thrust, 0 (off) to 65535 (full).
    pub thrust: u16,
}

/// A link that delivers commander setpoints.
pub trait CrazyflieLink {
    /// Sends one roll/pitch/yaw-rate/thrust setpoint.
    ///
    /// # Errors
    /// The link failed.
    fn send_rpyt(&mut self, setpoint: &RpytSetpoint) -> Result<(), HwError>;

    /// Stops the motors at once (the commander's STOP setpoint).
    ///
    /// # Errors
    /// The link failed.
    fn stop_motors(&mut self) -> Result<(), HwError>;

    /// The battery voltage, V, if the link reports telemetry (`None` if it does not; the
    /// default).
    ///
    /// # Errors
    /// The link failed.
    fn battery_volts(&mut self) -> Result<Option<f64>, HwError> {
        Ok(None)
    }
}

/// Collective thrust `T` (m/s², mass-normalised) to the commander's `u16`.
///
/// The force is `F = m T`, shared by four motors; each motor's thrust as a function of
/// its command `u` is the quadratic `f(u) = c2 u² + c1 u + c0` (newtons), and the map
/// solves `4 f(u) = F` for `u`, clamped to `[0, max_command]`. The default coefficients are
/// the published system identification of the Crazyflie 2.0 (Förster, ETH Zürich 2015:
/// c2 = 2.130295e-11, c1 = 1.032633e-6, c0 = 5.484560e-4), which hovers a 32 g vehicle at
/// u ≈ 40 900; re-identify them (or just check the hover command) for each vehicle and
/// battery.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ThrustMap {
    /// Vehicle mass, kg.
    pub mass_kg: f64,
    /// Per-motor thrust coefficients `[c0, c1, c2]`, N, N per unit, N per unit².
    pub motor_coefficients: [f64; 3],
    /// Largest command sent (a margin below 65535 keeps attitude authority at full thrust).
    pub max_command: u16,
}

impl Default for ThrustMap {
    fn default() -> Self {
        Self {
            mass_kg: 0.032,
            motor_coefficients: [5.484560e-4, 1.032633e-6, 2.130295e-11],
            max_command: 60_000,
        }
    }
}

impl ThrustMap {
    /// The command for a collective thrust `thrust_mps2`.
    ///
    /// # Errors
    /// [`HwError::NonFinite`] for NaN or ±∞.
    ///
    /// ```
    /// let map = dmpc_hw::crazyflie::ThrustMap::default();
    /// let hover = map.command(9.81).unwrap();
    /// assert!((40_000..42_000).contains(&hover));
    /// assert_eq!(map.command(0.0).unwrap(), 0);
    /// assert_eq!(map.command(1e9).unwrap(), 60_000);
    /// ```
    pub fn command(&self, thrust_mps2: f64) -> Result<u16, HwError> {
        if !thrust_mps2.is_finite() {
            return Err(HwError::NonFinite {
                name: "thrust",
                value: thrust_mps2,
            });
        }
        let per_motor = self.mass_kg * thrust_mps2.max(0.0) / 4.0;
        let [c0, c1, c2] = self.motor_coefficients;
        if per_motor <= c0 {
            return Ok(0);
        }
        // Positive root of c2 u² + c1 u + (c0 − f) = 0 (c1 u alone if c2 = 0).
        let u = if c2 > 0.0 {
            (-c1 + (c1 * c1 + 4.0 * c2 * (per_motor - c0)).sqrt()) / (2.0 * c2)
        } else {
            (per_motor - c0) / c1
        };
        Ok(u.clamp(0.0, f64::from(self.max_command)).round() as u16)
    }

    /// The collective thrust a command produces, m/s² (the inverse map).
    #[must_use]
    pub fn thrust_mps2(&self, command: u16) -> f64 {
        let u = f64::from(command);
        let [c0, c1, c2] = self.motor_coefficients;
        if command == 0 {
            return 0.0;
        }
        4.0 * (c2 * u * u + c1 * u + c0) / self.mass_kg
    }

    /// The hover command (`T = g`).
    ///
    /// # Errors
    /// Never for a finite `g`; kept for symmetry with [`command`](Self::command).
    pub fn hover_command(&self) -> Result<u16, HwError> {
        self.command(G)
    }
}

/// Limits and mapping of the multirotor commands.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CrazyflieConfig {
    /// Largest roll or pitch command, rad (MODEL.md §2.1: 0.5).
    pub max_tilt_rad: f64,
    /// Largest yaw-rate command, rad/s.
    pub max_yaw_rate_rad_s: f64,
    /// Largest collective thrust, m/s² (MODEL.md §2.1: 17).
    pub max_thrust_mps2: f64,
    /// Thrust mapping.
    pub thrust: ThrustMap,
}

impl Default for CrazyflieConfig {
    fn default() -> Self {
        Self {
            max_tilt_rad: 0.5,
            max_yaw_rate_rad_s: 200f64.to_radians(),
            max_thrust_mps2: 17.0,
            thrust: ThrustMap::default(),
        }
    }
}

/// Arming state.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ArmState {
    /// No setpoint is sent.
    Disarmed,
    /// The commander is unlocked; setpoints flow.
    Armed,
    /// Motors stopped by [`Crazyflie::emergency_stop`]; latched.
    EmergencyStopped,
}

/// The multirotor's command interface.
#[derive(Debug)]
pub struct Crazyflie<L: CrazyflieLink> {
    link: L,
    config: CrazyflieConfig,
    state: ArmState,
}

impl<L: CrazyflieLink> Crazyflie<L> {
    /// A disarmed vehicle behind `link`.
    ///
    /// ```
    /// use dmpc_hw::crazyflie::{Crazyflie, CrazyflieConfig, MockCrazyflie};
    /// let mut cf = Crazyflie::new(MockCrazyflie::default(), CrazyflieConfig::default());
    /// cf.arm().unwrap();
    /// let sp = cf.send(0.1, -0.7, 0.0, 9.81).unwrap(); // pitch clamped to -0.5 rad
    /// assert!((sp.pitch_deg + 28.6479).abs() < 1e-3);
    /// ```
    #[must_use]
    pub fn new(link: L, config: CrazyflieConfig) -> Self {
        Self {
            link,
            config,
            state: ArmState::Disarmed,
        }
    }

    /// Unlocks the commander with one zero-thrust setpoint.
    ///
    /// # Errors
    /// [`HwError::EmergencyStopped`] while the stop is latched; link errors.
    pub fn arm(&mut self) -> Result<(), HwError> {
        if self.state == ArmState::EmergencyStopped {
            return Err(HwError::EmergencyStopped);
        }
        self.link.send_rpyt(&RpytSetpoint {
            roll_deg: 0.0,
            pitch_deg: 0.0,
            yaw_rate_deg_s: 0.0,
            thrust: 0,
        })?;
        self.state = ArmState::Armed;
        Ok(())
    }

    /// Sends `u = [φ_c, θ_c, T]` and a yaw rate: angles clamped to `max_tilt_rad`, yaw
    /// rate to `max_yaw_rate_rad_s`, thrust to `[0, max_thrust_mps2]` and mapped to `u16`.
    /// Returns what was sent.
    ///
    /// # Errors
    /// [`HwError::NotArmed`], [`HwError::EmergencyStopped`],
    /// [`HwError::NonFinite`] (nothing is sent), link errors.
    pub fn send(
        &mut self,
        roll_rad: f64,
        pitch_rad: f64,
        yaw_rate_rad_s: f64,
        thrust_mps2: f64,
    ) -> Result<RpytSetpoint, HwError> {
        match self.state {
            ArmState::Disarmed => return Err(HwError::NotArmed),
            ArmState::EmergencyStopped => return Err(HwError::EmergencyStopped),
            ArmState::Armed => {}
        }
        for (name, value) in [
            ("roll", roll_rad),
            ("pitch", pitch_rad),
            ("yaw rate", yaw_rate_rad_s),
            ("thrust", thrust_mps2),
        ] {
            if !value.is_finite() {
                return Err(HwError::NonFinite { name, value });
            }
        }
        let c = &self.config;
        let tilt = |a: f64| a.clamp(-c.max_tilt_rad, c.max_tilt_rad).to_degrees() as f32;
        let setpoint = RpytSetpoint {
            roll_deg: tilt(roll_rad),
            pitch_deg: tilt(pitch_rad),
            yaw_rate_deg_s: yaw_rate_rad_s
                .clamp(-c.max_yaw_rate_rad_s, c.max_yaw_rate_rad_s)
                .to_degrees() as f32,
            thrust: c.thrust.command(thrust_mps2.min(c.max_thrust_mps2))?,
        };
        self.link.send_rpyt(&setpoint)?;
        Ok(setpoint)
    }

    /// Stops the motors and latches the stop: nothing more is sent until
    /// [`reset_emergency`](Self::reset_emergency). The stop is latched even if the link
    /// failed to deliver it.
    ///
    /// # Errors
    /// Link errors (the state is stopped regardless).
    pub fn emergency_stop(&mut self) -> Result<(), HwError> {
        self.state = ArmState::EmergencyStopped;
        self.link.stop_motors()
    }

    /// Stops sending (the commander levels after 500 ms and stops after 2 s).
    pub fn disarm(&mut self) {
        if self.state == ArmState::Armed {
            self.state = ArmState::Disarmed;
        }
    }

    /// Clears a latched emergency stop (to disarmed).
    pub fn reset_emergency(&mut self) {
        self.state = ArmState::Disarmed;
    }

    /// The arming state.
    #[must_use]
    pub fn state(&self) -> ArmState {
        self.state
    }

    /// The link.
    pub fn link_mut(&mut self) -> &mut L {
        &mut self.link
    }

    /// The limits and mapping.
    #[must_use]
    pub fn config(&self) -> &CrazyflieConfig {
        &self.config
    }

    /// The battery voltage the link reports, V (`None` without telemetry).
    ///
    /// # Errors
    /// Link errors.
    pub fn battery_volts(&mut self) -> Result<Option<f64>, HwError> {
        self.link.battery_volts()
    }
}

/// A link that records everything (tests, dry runs).
#[derive(Debug, Default, Clone, PartialEq)]
pub struct MockCrazyflie {
    /// Every setpoint sent.
    pub sent: Vec<RpytSetpoint>,
    /// How many STOP setpoints were sent.
    pub stops: u32,
    /// Fail the next this many sends (a radio dropout).
    pub fail_sends: u32,
}

impl CrazyflieLink for MockCrazyflie {
    fn send_rpyt(&mut self, setpoint: &RpytSetpoint) -> Result<(), HwError> {
        if self.fail_sends > 0 {
            self.fail_sends -= 1;
            return Err(HwError::Link("mock radio dropout".into()));
        }
        self.sent.push(*setpoint);
        Ok(())
    }

    fn stop_motors(&mut self) -> Result<(), HwError> {
        self.stops += 1;
        Ok(())
    }
}

#[cfg(feature = "crazyflie")]
pub use real::CrazyflieLibLink;

#[cfg(feature = "crazyflie")]
mod real {
    use super::{CrazyflieLink, RpytSetpoint};
    use crate::error::HwError;

    /// The real radio link through crazyflie-lib (Crazyradio PA, `radio://0/80/2M/E7E7E7E7E7`).
    /// It runs its own tokio runtime and blocks on each send.
    pub struct CrazyflieLibLink {
        runtime: tokio::runtime::Runtime,
        cf: crazyflie_lib::Crazyflie,
    }

    impl std::fmt::Debug for CrazyflieLibLink {
        fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
            f.write_str("CrazyflieLibLink")
        }
    }

    impl CrazyflieLibLink {
        /// Connects to the Crazyflie at `uri` (no radio scan: give the URI).
        ///
        /// # Errors
        /// [`HwError::Io`] if the runtime cannot start, [`HwError::Link`] if the radio or
        /// the vehicle does not answer.
        pub fn connect(uri: &str) -> Result<Self, HwError> {
            let runtime = tokio::runtime::Builder::new_multi_thread()
                .worker_threads(1)
                .enable_all()
                .build()?;
            let cf = runtime
                .block_on(async {
                    let context = crazyflie_lib::crazyflie_link::LinkContext::new();
                    crazyflie_lib::Crazyflie::connect_from_uri(
                        &context,
                        uri,
                        crazyflie_lib::NoTocCache,
                    )
                    .await
                })
                .map_err(|e| HwError::Link(format!("{uri}: {e}")))?;
            Ok(Self { runtime, cf })
        }
    }

    impl CrazyflieLink for CrazyflieLibLink {
        fn send_rpyt(&mut self, s: &RpytSetpoint) -> Result<(), HwError> {
            self.runtime
                .block_on(self.cf.commander.setpoint_rpyt(
                    s.roll_deg,
                    s.pitch_deg,
                    s.yaw_rate_deg_s,
                    s.thrust,
                ))
                .map_err(|e| HwError::Link(e.to_string()))
        }

        fn stop_motors(&mut self) -> Result<(), HwError> {
            self.runtime
                .block_on(self.cf.commander.setpoint_stop())
                .map_err(|e| HwError::Link(e.to_string()))
        }
    }

    impl Drop for CrazyflieLibLink {
        fn drop(&mut self) {
            self.runtime.block_on(self.cf.disconnect());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thrust_map_inverts_the_motor_model() {
        let map = ThrustMap::default();
        for t in [2.0, 5.0, 9.81, 12.0, 17.0] {
            let u = map.command(t).unwrap();
            let back = map.thrust_mps2(u);
            // One command unit is about 3e-5 N per motor: well under 0.01 m/s².
            assert!((back - t).abs() < 0.01, "{t} -> {u} -> {back}");
        }
        let hover = map.hover_command().unwrap();
        assert_eq!(
            hover, 40_922,
            "the identified CF2.0 hovers 32 g at about 40 900"
        );
        assert!(map.command(f64::NAN).is_err());
        assert_eq!(map.command(-3.0).unwrap(), 0);
        // Linear motors (c2 = 0) invert too.
        let linear = ThrustMap {
            motor_coefficients: [0.0, 1e-5, 0.0],
            ..ThrustMap::default()
        };
        assert_eq!(linear.command(10.0).unwrap(), 8000);
    }

    #[test]
    fn arming_limits_and_emergency_stop() {
        let mut cf = Crazyflie::new(MockCrazyflie::default(), CrazyflieConfig::default());
        assert!(matches!(
            cf.send(0.0, 0.0, 0.0, 9.81),
            Err(HwError::NotArmed)
        ));
        assert!(cf.link_mut().sent.is_empty());
        cf.arm().unwrap();
        assert_eq!(
            cf.link_mut().sent[0].thrust,
            0,
            "arming sends the unlock setpoint"
        );
        let sp = cf.send(-2.0, 0.25, 10.0, 30.0).unwrap();
        assert!((f64::from(sp.roll_deg) + 0.5f64.to_degrees()).abs() < 1e-4);
        assert!((f64::from(sp.pitch_deg) - 0.25f64.to_degrees()).abs() < 1e-4);
        assert!((f64::from(sp.yaw_rate_deg_s) - 200.0).abs() < 1e-3);
        assert_eq!(sp.thrust, ThrustMap::default().command(17.0).unwrap());
        let err = cf.send(0.0, f64::NAN, 0.0, 9.81).unwrap_err();
        assert!(err.to_string().contains("pitch"), "{err}");
        assert_eq!(cf.link_mut().sent.len(), 2);
        cf.emergency_stop().unwrap();
        assert_eq!(cf.link_mut().stops, 1);
        assert!(matches!(
            cf.send(0.0, 0.0, 0.0, 9.81),
            Err(HwError::EmergencyStopped)
        ));
        assert!(matches!(cf.arm(), Err(HwError::EmergencyStopped)));
        cf.reset_emergency();
        assert_eq!(cf.state(), ArmState::Disarmed);
        cf.arm().unwrap();
        cf.link_mut().fail_sends = 1;
        assert!(matches!(
            cf.send(0.0, 0.0, 0.0, 9.81),
            Err(HwError::Link(_))
        ));
        cf.send(0.0, 0.0, 0.0, 9.81).unwrap();
        cf.disarm();
        assert!(matches!(
            cf.send(0.0, 0.0, 0.0, 9.81),
            Err(HwError::NotArmed)
        ));
    }
}
