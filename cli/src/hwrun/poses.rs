//! The loop's estimate of each body from motion capture: the newest pose, when it came,
//! its roll, pitch and yaw from the quaternion, and its velocity, the first-order-filtered
//! finite difference of its positions,
//!
//! ```text
//! v ← v + α (Δp/Δt − v),   α = Δt / (τ + Δt)
//! ```
//!
//! with `Δt` the poses' own time stamps' difference and `τ = hw.pose.velocity_filter_secs`
//! (a sample older than the newest is dropped).

use std::time::Duration;

use hw::HwError;
use hw::pose::{PoseSample, PoseSource};

/// The bodies' names in messages, multirotor then carrier.
pub(super) const BODY_NAMES: [&str; 2] = ["multirotor", "carrier"];

/// One body's estimate from poses.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct BodyEstimate {
    /// The newest pose.
    pub(super) last: Option<PoseSample>,
    /// Host time it came, s.
    received_at: f64,
    /// Filtered velocity, world, m/s.
    pub(super) velocity: [f64; 3],
    /// Roll, pitch, yaw of the newest pose, rad.
    pub(super) rpy: [f64; 3],
}

impl BodyEstimate {
    /// Takes sample `s`, received at host time `now`, with the velocity filter's time
    /// constant `tau` (s).
    pub(super) fn update(&mut self, s: PoseSample, now: f64, tau: f64) {
        if let Some(prev) = self.last {
            let dt = s.t_secs - prev.t_secs;
            if dt > 0.0 {
                let a = dt / (tau + dt);
                for i in 0..3 {
                    let raw = (s.position_m[i] - prev.position_m[i]) / dt;
                    self.velocity[i] += a * (raw - self.velocity[i]);
                }
            } else if dt < 0.0 {
                return; // out of order
            }
        }
        self.rpy = s.roll_pitch_yaw_rad();
        self.last = Some(s);
        self.received_at = now;
    }

    /// Host time since the newest pose came (infinite if none did), s.
    pub(super) fn age(&self, now: f64) -> f64 {
        if self.last.is_some() {
            now - self.received_at
        } else {
            f64::INFINITY
        }
    }

    /// The newest position (NaN before the first pose), m.
    pub(super) fn position(&self) -> [f64; 3] {
        self.last.map_or([f64::NAN; 3], |s| s.position_m)
    }
}

/// Takes every pose waiting in `poses` (at most 10 000, so a flood of datagrams cannot
/// stall the loop) into the estimates of `bodies`; other bodies' poses and malformed
/// samples are skipped.
pub(super) fn drain<P: PoseSource>(
    poses: &mut P,
    bodies: [u8; 2],
    est: &mut [BodyEstimate; 2],
    now: f64,
    tau: f64,
) -> Result<(), HwError> {
    for _ in 0..10_000 {
        match poses.next_pose(Duration::ZERO) {
            Ok(Some(s)) => {
                if let Some(i) = bodies.iter().position(|b| *b == s.body) {
                    est[i].update(s, now, tau);
                }
            }
            Ok(None) => return Ok(()),
            // A malformed sample is skipped; the source stays usable.
            Err(HwError::Pose(_)) => {}
            Err(e) => return Err(e),
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(t_secs: f64, x_m: f64) -> PoseSample {
        PoseSample {
            t_secs,
            body: 0,
            position_m: [x_m, 0.0, 1.0],
            orientation_wxyz: [1.0, 0.0, 0.0, 0.0],
        }
    }

    #[test]
    fn the_velocity_is_the_filtered_difference_with_alpha_dt_over_tau_plus_dt() {
        // 1 m/s in x, poses 10 ms apart, τ = 20 ms: α = 1/3, so v = 0, 1/3, 5/9, 19/27.
        let mut e = BodyEstimate::default();
        assert!(e.age(0.0).is_infinite());
        let expected = [0.0, 1.0 / 3.0, 5.0 / 9.0, 19.0 / 27.0];
        for (k, v) in expected.iter().enumerate() {
            let t = 0.01 * k as f64;
            e.update(at(t, t), 10.0 + t, 0.02);
            assert!((e.velocity[0] - v).abs() < 1e-12, "{k}: {:?}", e.velocity);
        }
        // An out-of-order pose is dropped: nothing changes.
        e.update(at(0.015, 5.0), 11.0, 0.02);
        assert!((e.velocity[0] - 19.0 / 27.0).abs() < 1e-12);
        assert!((e.position()[0] - 0.03).abs() < 1e-15, "{:?}", e.position());
        assert!((e.age(10.5) - 0.47).abs() < 1e-12);
    }
}
