//! Fixtures for the cross-crate integration tests: nonlinear benchmark OCPs that are not
//! part of the product (cart-pole, unicycle parking) and closed-loop helpers.

#![warn(missing_docs)]

use dmpc::models::Unicycle;
use solver::discretize::rk4_step_or_nan;
use solver::{Bounds, OcpDims, OcpModel, Scalar};

/// Cart-pole swing-up. State `[s, θ, ṡ, θ̇]` with `θ = 0` hanging down and `θ = π`
/// upright, input the cart force `F` (N):
///
/// ```text
/// s̈ = (F + m_p sinθ (l θ̇² + g cosθ)) / (m_c + m_p sin²θ)
/// θ̈ = (−F cosθ − m_p l θ̇² cosθ sinθ − (m_c + m_p) g sinθ) / (l (m_c + m_p sin²θ))
/// ```
#[derive(Debug, Clone)]
pub struct CartPole {
    /// Horizon.
    pub horizon: usize,
    /// Step, s.
    pub dt_secs: f64,
    /// Cart mass, kg.
    pub cart_mass: f64,
    /// Pole mass, kg.
    pub pole_mass: f64,
    /// Pole length, m.
    pub length: f64,
    /// Force bound, N.
    pub max_force: f64,
}

impl Default for CartPole {
    fn default() -> Self {
        Self {
            horizon: 50,
            dt_secs: 0.05,
            cart_mass: 1.0,
            pole_mass: 0.3,
            length: 0.5,
            max_force: 15.0,
        }
    }
}

impl CartPole {
    /// Continuous dynamics.
    pub fn xdot<T: Scalar>(&self, x: &[T], u: &[T], xd: &mut [T]) {
        let (mc, mp, l, g) = (self.cart_mass, self.pole_mass, self.length, 9.81);
        let (s, c) = (x[1].sin(), x[1].cos());
        let w2 = x[3] * x[3];
        let den = s * s * mp + mc;
        xd[0] = x[2];
        xd[1] = x[3];
        xd[2] = (u[0] + s * mp * (w2 * l + c * g)) / den;
        xd[3] = (-u[0] * c - w2 * c * s * (mp * l) - s * ((mc + mp) * g)) / (den * l);
    }

    /// Bounds: force limit, cart track ±2 m.
    #[must_use]
    pub fn bounds(&self) -> Bounds {
        let inf = f64::INFINITY;
        Bounds::unbounded(&self.dims())
            .with_input_bounds(&[-self.max_force], &[self.max_force])
            .with_state_bounds(&[-2.0, -inf, -inf, -inf], &[2.0, inf, inf, inf])
    }
}

/// Upright target of the cart-pole.
pub const CART_POLE_UP: [f64; 4] = [0.0, std::f64::consts::PI, 0.0, 0.0];

impl OcpModel for CartPole {
    fn dims(&self) -> OcpDims {
        OcpDims {
            horizon: self.horizon,
            nx: 4,
            nu: 1,
            nr: 5,
            nr_terminal: 4,
            ..Default::default()
        }
    }

    fn dynamics<T: Scalar>(
        &self,
        _k: usize,
        x: &[T],
        u: &[T],
        _p: &[T],
        _th: &[f64],
        xn: &mut [T],
    ) {
        rk4_step_or_nan::<T, 4>(x, self.dt_secs, |x, xd| self.xdot(x, u, xd), xn);
    }

    fn stage_residual<T: Scalar>(
        &self,
        _k: usize,
        x: &[T],
        u: &[T],
        _p: &[T],
        _th: &[f64],
        r: &mut [T],
    ) {
        let w = [0.1, 1.0, 0.01, 0.01];
        for i in 0..4 {
            r[i] = (x[i] - CART_POLE_UP[i]) * w[i];
        }
        r[4] = u[0] * 0.1;
    }

    fn terminal_residual<T: Scalar>(&self, x: &[T], _p: &[T], _th: &[f64], r: &mut [T]) {
        for i in 0..4 {
            r[i] = (x[i] - CART_POLE_UP[i]) * 30.0;
        }
    }
}

/// Parking a unicycle at a pose: `½‖W(x − x_target)‖² + ½‖R u‖²` per stage, a heavy
/// terminal pose cost, arena and input bounds from [`Unicycle`].
#[derive(Debug, Clone)]
pub struct UnicycleParking {
    /// Carrier model.
    pub model: Unicycle,
    /// Horizon.
    pub horizon: usize,
    /// Step, s.
    pub dt_secs: f64,
    /// Target pose `[px, py, ψ]`.
    pub target: [f64; 3],
}

impl Default for UnicycleParking {
    fn default() -> Self {
        Self {
            model: Unicycle::default(),
            horizon: 40,
            dt_secs: 0.1,
            target: [0.0, 0.0, 0.0],
        }
    }
}

impl UnicycleParking {
    /// Bounds of the carrier model.
    #[must_use]
    pub fn bounds(&self) -> Bounds {
        let (xl, xu) = self.model.state_bounds();
        let (ul, uu) = self.model.input_bounds();
        Bounds::unbounded(&self.dims())
            .with_state_bounds(&xl, &xu)
            .with_input_bounds(&ul, &uu)
    }
}

impl OcpModel for UnicycleParking {
    fn dims(&self) -> OcpDims {
        OcpDims {
            horizon: self.horizon,
            nx: 3,
            nu: 2,
            nr: 5,
            nr_terminal: 3,
            ..Default::default()
        }
    }

    fn dynamics<T: Scalar>(
        &self,
        _k: usize,
        x: &[T],
        u: &[T],
        _p: &[T],
        _th: &[f64],
        xn: &mut [T],
    ) {
        self.model.step(x, u, self.dt_secs, xn);
    }

    fn stage_residual<T: Scalar>(
        &self,
        _k: usize,
        x: &[T],
        u: &[T],
        _p: &[T],
        _th: &[f64],
        r: &mut [T],
    ) {
        for i in 0..3 {
            r[i] = (x[i] - self.target[i]) * 1.0;
        }
        r[3] = u[0] * 0.3;
        r[4] = u[1] * 0.1;
    }

    fn terminal_residual<T: Scalar>(&self, x: &[T], _p: &[T], _th: &[f64], r: &mut [T]) {
        for i in 0..3 {
            r[i] = (x[i] - self.target[i]) * 20.0;
        }
    }
}
