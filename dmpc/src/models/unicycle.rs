//! The platform carrier as a unicycle (SPEC 4.2): state `[px, py, ψ]`, input `[v, ω]`,
//! `ṗx = v cosψ`, `ṗy = v sinψ`, `ψ̇ = ω`.

use solver::Scalar;
use solver::discretize::rk4_step;

/// State dimension.
pub const NX: usize = 3;
/// Input dimension.
pub const NU: usize = 2;

/// Parameters and limits of the unicycle carrier.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Unicycle {
    /// Speed bound |v|, m/s.
    pub max_speed: f64,
    /// Turn-rate bound |ω|, rad/s.
    pub max_turn_rate: f64,
    /// Arena half-width: |px|, |py| ≤ this, m.
    pub arena_half_width: f64,
    /// Mass (for kinetic energy), kg.
    pub mass_kg: f64,
}

impl Default for Unicycle {
    fn default() -> Self {
        Self {
            max_speed: 1.0,
            max_turn_rate: 2.0,
            arena_half_width: 1.5,
            mass_kg: 50.0,
        }
    }
}

impl Unicycle {
    /// Continuous dynamics.
    pub fn xdot<T: Scalar>(&self, x: &[T], u: &[T], xdot: &mut [T]) {
        xdot[0] = u[0] * x[2].cos();
        xdot[1] = u[0] * x[2].sin();
        xdot[2] = u[1];
    }

    /// One RK4 step with the input held.
    pub fn step<T: Scalar>(&self, x: &[T], u: &[T], dt_secs: f64, x_next: &mut [T]) {
        rk4_step(x, dt_secs, |x, xd| self.xdot(x, u, xd), x_next);
    }

    /// State bounds: the arena in position, heading free.
    #[must_use]
    pub fn state_bounds(&self) -> ([f64; NX], [f64; NX]) {
        let a = self.arena_half_width;
        ([-a, -a, f64::NEG_INFINITY], [a, a, f64::INFINITY])
    }

    /// Input bounds.
    #[must_use]
    pub fn input_bounds(&self) -> ([f64; NU], [f64; NU]) {
        (
            [-self.max_speed, -self.max_turn_rate],
            [self.max_speed, self.max_turn_rate],
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn constant_turn_follows_a_circle() {
        // v = 0.5, ω = 1: a circle of radius 0.5; after π s the vehicle is at (0, 1) from (0,0,0).
        let m = Unicycle::default();
        let mut x = [0.0_f64; NX];
        let dt = 1e-3;
        for _ in 0..(std::f64::consts::PI / dt).round() as usize {
            let mut xn = [0.0; NX];
            m.step(&x, &[0.5, 1.0], dt, &mut xn);
            x = xn;
        }
        assert!(x[0].abs() < 1e-3 && (x[1] - 1.0).abs() < 1e-3, "{x:?}");
    }
}
