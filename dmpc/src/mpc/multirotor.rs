//! The multirotor's OCP (MODEL.md §5), horizon `N_m`, step `δ_m`, goal `g^m ∈ R³`:
//!
//! ```text
//! J^m = Σ_{k=1..N} (x_k − x_g)ᵀQ_m(x_k − x_g) + (u_{k−1} − u_hover)ᵀR_m(u_{k−1} − u_hover)
//!     + (g^m − [g^s, z_c])ᵀ W_m (g^m − [g^s, z_c])
//! ```
//!
//! with `x_g = [g^m, 0, 0, 0, 0, 0]`, plus the tilt term (paper eq. tilt_M), active once
//! landing is allowed:
//!
//! ```text
//! J^m_tilt = λ_u Σ_{k=1..N} h(e_g) μ([g^s, t0 + δ_m k]) = c_tilt · h(g^m_z − z_d)
//! ```
//!
//! The query position is the platform's shared goal, so the sum is a constant of each
//! solve, `c_tilt = λ_u Σ_k μ_k`, computed by the agent. Parameters
//! `θ = [g^s_x, g^s_y, z_c, c_tilt, z_d]` ([`Param`]).

use solver::{Bounds, OcpDims, OcpModel, Scalar};

use super::weighted;
use crate::landing::landing_function;
use crate::models::multirotor::{Multirotor, NU, NX};

/// The multirotor OCP's parameter vector `θ`, by name.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Param {
    /// The platform's last goal `g^s`, m.
    pub platform_goal: [f64; 2],
    /// The coupling altitude `z_c`, m.
    pub coupling_altitude_m: f64,
    /// `c_tilt = λ_u Σ_k μ_k`, the tilt term's weight on `h(e_g)` (0 while approaching).
    pub tilt_weight: f64,
    /// The deck height `z_d`, m.
    pub deck_height_m: f64,
}

/// Length of the parameter vector.
pub const N_PARAM: usize = 5;

impl Param {
    /// `θ` in the order the OCP reads it.
    #[must_use]
    pub fn to_array(&self) -> [f64; N_PARAM] {
        [
            self.platform_goal[0],
            self.platform_goal[1],
            self.coupling_altitude_m,
            self.tilt_weight,
            self.deck_height_m,
        ]
    }
}

/// Number of goal variables.
pub const NP: usize = 3;
/// Width of a stage's variables `(x, u, g^m)`.
pub const NZ: usize = NX + NU + NP;

/// Diagonal weights of the multirotor OCP.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MultirotorWeights {
    /// State tracking `Q_m`.
    pub q: [f64; NX],
    /// Input about hover `R_m`.
    pub r: [f64; NU],
    /// Goal coupling `W_m`.
    pub w: [f64; NP],
}

impl Default for MultirotorWeights {
    /// The validated weights of MODEL.md §5.4.
    fn default() -> Self {
        Self {
            q: [100.0, 100.0, 100.0, 1.0, 1.0, 1.0, 0.1, 0.1],
            r: [1.0, 1.0, 0.01],
            w: [1e4, 1e4, 1e4],
        }
    }
}

/// The multirotor's OCP.
#[derive(Debug, Clone, PartialEq)]
pub struct MultirotorOcp {
    /// Vehicle model.
    pub model: Multirotor,
    /// Horizon `N_m`.
    pub horizon: usize,
    /// Step `δ_m`, s.
    pub dt_secs: f64,
    /// Weights.
    pub weights: MultirotorWeights,
    /// Lower bounds of the goal (arena, deck height).
    pub goal_lb: [f64; NP],
    /// Upper bounds of the goal.
    pub goal_ub: [f64; NP],
    /// Holding height `h_d` of the landing function, m.
    pub holding_height_m: f64,
    /// Weight `ρ_v` of the soft speed limit, per (m/s)² (see [`MultirotorOcp::bounds`]).
    pub speed_penalty: f64,
}

impl Default for MultirotorOcp {
    fn default() -> Self {
        Self {
            model: Multirotor::default(),
            horizon: 20,
            dt_secs: 0.02,
            weights: MultirotorWeights::default(),
            goal_lb: [-1.5, -1.5, 1.0],
            goal_ub: [1.5, 1.5, 3.0],
            holding_height_m: 0.16,
            speed_penalty: 1e3,
        }
    }
}

impl MultirotorOcp {
    /// Box bounds: the model's state and input limits and the goal box, except the speed
    /// limit `|v_i| ≤ v_max`, which is soft: the residual `√(2ρ_v) max(0, |v_i| − v_max)`
    /// on every stage. A hard speed bound makes the QP infeasible whenever the vehicle is
    /// at the limit with its attitude still accelerating it (the attitude lags the command
    /// by τ ≈ 0.2 s, so no input can stop the speed from growing in the first stages).
    #[must_use]
    pub fn bounds(&self) -> Bounds {
        let (mut xl, mut xu) = self.model.state_bounds();
        for i in 3..6 {
            xl[i] = f64::NEG_INFINITY;
            xu[i] = f64::INFINITY;
        }
        let (ul, uu) = self.model.input_bounds();
        Bounds::unbounded(&self.dims())
            .with_state_bounds(&xl, &xu)
            .with_input_bounds(&ul, &uu)
            .with_global_bounds(&self.goal_lb, &self.goal_ub)
    }

    fn tracking<T: Scalar>(&self, x: &[T], goal: &[T], r: &mut [T]) {
        let zero = T::zero();
        let xg = [goal[0], goal[1], goal[2], zero, zero, zero, zero, zero];
        weighted(&self.weights.q, x, &xg, &mut r[..NX]);
        let (v_max, scale) = (self.model.max_speed, (2.0 * self.speed_penalty).sqrt());
        for i in 0..3 {
            let v = x[3 + i];
            r[NX + i] = if v.re() > v_max {
                (v - v_max) * scale
            } else if v.re() < -v_max {
                (v + v_max) * scale
            } else {
                T::zero()
            };
        }
    }
}

impl OcpModel for MultirotorOcp {
    fn dims(&self) -> OcpDims {
        OcpDims {
            horizon: self.horizon,
            nx: NX,
            nu: NU,
            np: NP,
            n_param: N_PARAM,
            nr: NX + 3 + NU,
            nr_terminal: NX + 3,
            nr_global: NP,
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
        x_next: &mut [T],
    ) {
        self.model.step(x, u, self.dt_secs, x_next);
    }

    /// The RK4 step's Jacobian by hand ([`Multirotor::step_jacobian`]); the goal columns
    /// stay zero.
    #[allow(clippy::too_many_arguments)]
    fn dynamics_jacobian(
        &self,
        _k: usize,
        x: &[f64],
        u: &[f64],
        _p: &[f64],
        _th: &[f64],
        x_next: &mut [f64],
        jac: &mut [f64],
    ) -> bool {
        self.model
            .step_jacobian(x, u, self.dt_secs, x_next, jac, NZ);
        true
    }

    /// `λᵀ∇²f` of the RK4 step on its five nonlinear variables
    /// ([`Multirotor::step_hessian`]); the goal rows and columns get nothing.
    #[allow(clippy::too_many_arguments)]
    fn dynamics_hessian(
        &self,
        _k: usize,
        x: &[f64],
        u: &[f64],
        _p: &[f64],
        _th: &[f64],
        lambda: &[f64],
        hess: &mut [f64],
    ) -> bool {
        self.model
            .step_hessian(x, u, self.dt_secs, lambda, hess, NZ);
        true
    }

    fn stage_residual<T: Scalar>(
        &self,
        k: usize,
        x: &[T],
        u: &[T],
        p: &[T],
        _th: &[f64],
        r: &mut [T],
    ) {
        if k == 0 {
            // x_0 is fixed; the cost's state sum starts at k = 1.
            r[..NX + 3].fill(T::zero());
        } else {
            self.tracking(x, p, &mut r[..NX + 3]);
        }
        let hover = self.model.hover_input().map(T::from);
        weighted(&self.weights.r, u, &hover, &mut r[NX + 3..]);
    }

    /// Weighted differences (and, for the multirotor, the piecewise-affine soft speed
    /// limit): the exact Hessian of `½‖r‖²` is `J_rᵀJ_r`.
    fn residuals_affine(&self) -> bool {
        true
    }

    fn terminal_residual<T: Scalar>(&self, x: &[T], p: &[T], _th: &[f64], r: &mut [T]) {
        self.tracking(x, p, r);
    }

    fn global_residual<T: Scalar>(&self, p: &[T], th: &[f64], r: &mut [T]) {
        let target = [T::from(th[0]), T::from(th[1]), T::from(th[2])];
        weighted(&self.weights.w, p, &target, r);
    }

    /// `c_tilt · h(g^m_z − z_d)`.
    fn global_cost<T: Scalar>(&self, p: &[T], th: &[f64]) -> T {
        if th[3] == 0.0 {
            return T::zero();
        }
        landing_function(p[2] - th[4], self.holding_height_m) * th[3]
    }
}

#[cfg(test)]
#[allow(clippy::float_cmp)] // exact values by construction
mod tests {
    use super::*;

    #[test]
    fn speed_limit_is_a_soft_residual_beyond_the_limit_only() {
        let ocp = MultirotorOcp::default();
        let mut r = [0.0; NX + 3 + NU];
        let goal = [0.0, 0.0, 1.0];
        let u = [0.0, 0.0, 9.81];
        let x = [0.0, 0.0, 1.0, 2.5, -1.0, -3.0, 0.0, 0.0];
        ocp.stage_residual(1, &x, &u, &goal, &[0.0; N_PARAM], &mut r);
        let s = (2.0 * 1e3_f64).sqrt();
        assert!((r[NX] - 0.5 * s).abs() < 1e-12);
        assert_eq!(r[NX + 1], 0.0);
        assert!((r[NX + 2] + 1.0 * s).abs() < 1e-12);
        // The speed entries of the box are free; attitude stays hard.
        let b = ocp.bounds();
        assert!(b.x_ub[3][3].is_infinite() && b.x_ub[3][6] == 0.5);
    }
}
