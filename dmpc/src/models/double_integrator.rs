//! The multirotor as a double integrator `ṗ = v`, `v̇ = a` with input `u = a` (MODEL.md §2.1,
//! what the paper's authors flew through the Crazyflie's velocity controller).

use solver::Scalar;

/// State dimension.
pub const NX: usize = 6;
/// Input dimension.
pub const NU: usize = 3;

/// Limits of the double integrator.
#[derive(Debug, Clone, PartialEq)]
pub struct DoubleIntegrator {
    /// Bound on each acceleration component, m/s².
    pub max_accel: f64,
    /// Bound on each velocity component, m/s.
    pub max_speed: f64,
}

impl Default for DoubleIntegrator {
    fn default() -> Self {
        Self {
            max_accel: 5.0,
            max_speed: 2.0,
        }
    }
}

impl DoubleIntegrator {
    /// Continuous dynamics.
    pub fn xdot<T: Scalar>(&self, x: &[T], u: &[T], xdot: &mut [T]) {
        xdot[..3].copy_from_slice(&x[3..6]);
        xdot[3..6].copy_from_slice(&u[..3]);
    }

    /// The exact discretisation with the input held (RK4 is exact here too):
    /// `p⁺ = p + h v + h²/2 a`, `v⁺ = v + h a`.
    pub fn step<T: Scalar>(&self, x: &[T], u: &[T], dt_secs: f64, x_next: &mut [T]) {
        for i in 0..3 {
            x_next[i] = x[i] + x[3 + i] * dt_secs + u[i] * (0.5 * dt_secs * dt_secs);
            x_next[3 + i] = x[3 + i] + u[i] * dt_secs;
        }
    }
}
