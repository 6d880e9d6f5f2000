//! The ground robot (Clearpath Husky, MODEL.md §2.2): unicycle velocity commands `u = [v, ω]`
//! (m/s, rad/s), clamped to the model's limits, with a watchdog that stops the robot
//! when the commands stop.
//!
//! [`GroundRobot`] wraps any [`GroundLink`] (a ROS `cmd_vel` bridge, a serial base
//! controller); the host calls [`command`](GroundRobot::command) at its control rate and
//! [`tick`](GroundRobot::tick) in its loop. Time is the caller's clock (MODEL.md §1: seconds
//! since the trial started), so the watchdog is testable and runs on simulated time too.

use std::time::Duration;

use crate::error::HwError;

/// Limits of the velocity commands (MODEL.md §2.2 defaults).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GroundConfig {
    /// Largest |v|, m/s.
    pub max_speed_mps: f64,
    /// Largest |ω|, rad/s.
    pub max_yaw_rate_rad_s: f64,
    /// Time without a command after which a stop (0, 0) is sent.
    pub watchdog: Duration,
}

impl Default for GroundConfig {
    fn default() -> Self {
        Self {
            max_speed_mps: 1.0,
            max_yaw_rate_rad_s: 2.0,
            watchdog: Duration::from_millis(500),
        }
    }
}

/// A link that delivers velocity commands.
pub trait GroundLink {
    /// Sends `(v, ω)`.
    ///
    /// # Errors
    /// The link failed.
    fn send_velocity(&mut self, v_mps: f64, omega_rad_s: f64) -> Result<(), HwError>;
}

/// The ground robot's command interface.
#[derive(Debug)]
pub struct GroundRobot<L: GroundLink> {
    link: L,
    config: GroundConfig,
    last_command: Option<Duration>,
    stopped: bool,
}

impl<L: GroundLink> GroundRobot<L> {
    /// A robot behind `link`, considered stopped.
    ///
    /// ```
    /// use std::time::Duration;
    /// use dmpc_hw::ground::{GroundConfig, GroundRobot, MockGroundLink};
    /// let mut robot = GroundRobot::new(MockGroundLink::default(), GroundConfig::default());
    /// assert_eq!(robot.command(Duration::ZERO, 3.0, -0.5).unwrap(), [1.0, -0.5]);
    /// assert!(robot.tick(Duration::from_millis(600)).unwrap()); // watchdog stop
    /// ```
    #[must_use]
    pub fn new(link: L, config: GroundConfig) -> Self {
        Self {
            link,
            config,
            last_command: None,
            stopped: true,
        }
    }

    /// Sends `(v, ω)` clamped to the limits at time `now`; returns what was sent.
    ///
    /// # Errors
    /// [`HwError::NonFinite`] (nothing is sent), link errors.
    pub fn command(
        &mut self,
        now: Duration,
        v_mps: f64,
        omega_rad_s: f64,
    ) -> Result<[f64; 2], HwError> {
        for (name, value) in [("v", v_mps), ("omega", omega_rad_s)] {
            if !value.is_finite() {
                return Err(HwError::NonFinite { name, value });
            }
        }
        let c = &self.config;
        let v = v_mps.clamp(-c.max_speed_mps, c.max_speed_mps);
        let w = omega_rad_s.clamp(-c.max_yaw_rate_rad_s, c.max_yaw_rate_rad_s);
        self.link.send_velocity(v, w)?;
        self.last_command = Some(now);
        self.stopped = false;
        Ok([v, w])
    }

    /// Runs the watchdog at time `now`: sends one stop if the last command is older than
    /// the watchdog period. Returns whether it stopped the robot now.
    ///
    /// # Errors
    /// Link errors (the stop is retried at the next tick).
    pub fn tick(&mut self, now: Duration) -> Result<bool, HwError> {
        let expired = self
            .last_command
            .is_none_or(|t| now.saturating_sub(t) > self.config.watchdog);
        if self.stopped || !expired {
            return Ok(false);
        }
        self.stop()?;
        Ok(true)
    }

    /// Sends a stop now.
    ///
    /// # Errors
    /// Link errors.
    pub fn stop(&mut self) -> Result<(), HwError> {
        self.link.send_velocity(0.0, 0.0)?;
        self.stopped = true;
        Ok(())
    }

    /// The link.
    #[must_use]
    pub fn link(&self) -> &L {
        &self.link
    }

    /// The link.
    pub fn link_mut(&mut self) -> &mut L {
        &mut self.link
    }

    /// The limits.
    #[must_use]
    pub fn config(&self) -> &GroundConfig {
        &self.config
    }
}

/// A link that records everything.
#[derive(Debug, Default, Clone, PartialEq)]
pub struct MockGroundLink {
    /// Every `(v, ω)` sent.
    pub sent: Vec<(f64, f64)>,
    /// Fail the next this many sends.
    pub fail_sends: u32,
}

impl GroundLink for MockGroundLink {
    fn send_velocity(&mut self, v_mps: f64, omega_rad_s: f64) -> Result<(), HwError> {
        if self.fail_sends > 0 {
            self.fail_sends -= 1;
            return Err(HwError::Link("mock base controller offline".into()));
        }
        self.sent.push((v_mps, omega_rad_s));
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ms(t: u64) -> Duration {
        Duration::from_millis(t)
    }

    #[test]
    #[allow(clippy::float_cmp)] // clamping returns the bound itself; values pass through
    fn limits_and_watchdog() {
        let mut r = GroundRobot::new(MockGroundLink::default(), GroundConfig::default());
        assert!(!r.tick(ms(0)).unwrap(), "already stopped: nothing sent");
        assert_eq!(r.command(ms(0), -1.5, 2.5).unwrap(), [-1.0, 2.0]);
        assert!(r.command(ms(10), f64::NAN, 0.0).is_err());
        assert_eq!(r.command(ms(100), 0.3, 0.1).unwrap(), [0.3, 0.1]);
        assert!(
            !r.tick(ms(600)).unwrap(),
            "500 ms have not passed since 100 ms"
        );
        assert!(r.tick(ms(601)).unwrap());
        assert!(!r.tick(ms(700)).unwrap(), "one stop only");
        assert_eq!(r.link_mut().sent, vec![(-1.0, 2.0), (0.3, 0.1), (0.0, 0.0)]);
        // A failed stop is retried at the next tick.
        r.command(ms(1000), 0.5, 0.0).unwrap();
        r.link_mut().fail_sends = 1;
        assert!(r.tick(ms(1600)).is_err());
        assert!(r.tick(ms(1620)).unwrap());
        assert_eq!(r.link_mut().sent.last(), Some(&(0.0, 0.0)));
    }
}
