//! The multirotor with a roll/pitch/thrust commander (SPEC 4.1).
//!
//! State `x = [px, py, pz, vx, vy, vz, φ, θ]`, input `u = [φ_c, θ_c, T]` (T is the
//! mass-normalised collective thrust, m/s²), yaw held at zero:
//!
//! ```text
//! ṗ  = v
//! v̇x = T cosφ sinθ − dx vx
//! v̇y = −T sinφ     − dy vy
//! v̇z = T cosφ cosθ − g − dz vz
//! φ̇  = (kφ φ_c − φ) / τφ
//! θ̇  = (kθ θ_c − θ) / τθ
//! ```

use solver::Scalar;
use solver::discretize::rk4_step;

use super::GRAVITY;

/// State dimension.
pub const NX: usize = 8;
/// Input dimension.
pub const NU: usize = 3;

/// Parameters of the multirotor model and its limits.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Multirotor {
    /// Gravity, m/s².
    pub gravity: f64,
    /// Roll response time constant τφ, s.
    pub tau_roll_secs: f64,
    /// Roll response gain kφ.
    pub gain_roll: f64,
    /// Pitch response time constant τθ, s.
    pub tau_pitch_secs: f64,
    /// Pitch response gain kθ.
    pub gain_pitch: f64,
    /// Linear drag coefficients (dx, dy, dz), 1/s.
    pub drag: [f64; 3],
    /// Bound on the commanded roll and pitch |φ_c|, |θ_c|, rad.
    pub max_tilt_cmd_rad: f64,
    /// Thrust range [T_min, T_max], m/s².
    pub thrust_range: [f64; 2],
    /// Bound on the roll and pitch angles |φ|, |θ|, rad.
    pub max_tilt_rad: f64,
    /// Bound on each velocity component, m/s.
    pub max_speed: f64,
}

impl Default for Multirotor {
    /// The identified Crazyflie 2.1 of SPEC 4.1.
    fn default() -> Self {
        Self {
            gravity: GRAVITY,
            tau_roll_secs: 0.25,
            gain_roll: 1.03,
            tau_pitch_secs: 0.17,
            gain_pitch: 1.035,
            drag: [0.0; 3],
            max_tilt_cmd_rad: 0.5,
            thrust_range: [2.0, 17.0],
            max_tilt_rad: 0.5,
            max_speed: 2.0,
        }
    }
}

impl Multirotor {
    /// The hover input `[0, 0, g]`.
    #[must_use]
    pub fn hover_input(&self) -> [f64; NU] {
        [0.0, 0.0, self.gravity]
    }

    /// Continuous dynamics `ẋ = f(x, u)`.
    pub fn xdot<T: Scalar>(&self, x: &[T], u: &[T], xdot: &mut [T]) {
        let (phi, theta) = (x[6], x[7]);
        let thrust = u[2];
        xdot[0] = x[3];
        xdot[1] = x[4];
        xdot[2] = x[5];
        xdot[3] = thrust * phi.cos() * theta.sin() - x[3] * self.drag[0];
        xdot[4] = -thrust * phi.sin() - x[4] * self.drag[1];
        xdot[5] = thrust * phi.cos() * theta.cos() - self.gravity - x[5] * self.drag[2];
        xdot[6] = (u[0] * self.gain_roll - phi) / self.tau_roll_secs;
        xdot[7] = (u[1] * self.gain_pitch - theta) / self.tau_pitch_secs;
    }

    /// One RK4 step of length `dt_secs` with the input held.
    pub fn step<T: Scalar>(&self, x: &[T], u: &[T], dt_secs: f64, x_next: &mut [T]) {
        rk4_step(x, dt_secs, |x, xd| self.xdot(x, u, xd), x_next);
    }

    /// Lower and upper state bounds (positions unbounded).
    #[must_use]
    pub fn state_bounds(&self) -> ([f64; NX], [f64; NX]) {
        let inf = f64::INFINITY;
        let (v, a) = (self.max_speed, self.max_tilt_rad);
        (
            [-inf, -inf, -inf, -v, -v, -v, -a, -a],
            [inf, inf, inf, v, v, v, a, a],
        )
    }

    /// Lower and upper input bounds.
    #[must_use]
    pub fn input_bounds(&self) -> ([f64; NU], [f64; NU]) {
        let c = self.max_tilt_cmd_rad;
        ([-c, -c, self.thrust_range[0]], [c, c, self.thrust_range[1]])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hover_is_an_equilibrium() {
        let m = Multirotor::default();
        let x = [0.3, -0.2, 1.3, 0.0, 0.0, 0.0, 0.0, 0.0];
        let mut xd = [1.0; NX];
        m.xdot(&x, &m.hover_input(), &mut xd);
        assert!(xd.iter().all(|v| v.abs() < 1e-15), "{xd:?}");
    }

    #[test]
    fn attitude_is_first_order_with_gain() {
        // θ̇ = (kθ θ_c − θ)/τθ from θ = 0: after one τ, θ = kθ θ_c (1 − e⁻¹).
        let m = Multirotor::default();
        let mut x = [0.0; NX];
        let u = [0.0, 0.2, m.gravity];
        let dt = 1e-3;
        let steps = (m.tau_pitch_secs / dt).round() as usize;
        for _ in 0..steps {
            let mut xn = [0.0; NX];
            m.step(&x, &u, dt, &mut xn);
            x = xn;
        }
        let expected = m.gain_pitch * 0.2 * (1.0 - (-1.0_f64).exp());
        assert!((x[7] - expected).abs() < 1e-9, "{} vs {expected}", x[7]);
        // Positive pitch accelerates forward (+x).
        assert!(x[3] > 0.0);
    }
}
