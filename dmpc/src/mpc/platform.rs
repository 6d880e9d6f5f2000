//! The platform's OCP (MODEL.md §5), horizon `N_s`, step `δ_s`, goal `g^s ∈ R²`:
//!
//! ```text
//! J^s = Σ_{k=1..N} (q_k − g^s)ᵀQ_s(q_k − g^s) + u_{k−1}ᵀR_s u_{k−1}
//!     + (g^s − g^m_xy)ᵀ W_s (g^s − g^m_xy)
//! ```
//!
//! plus the map terms (paper eq. tilt_S), with `N_w` even phases `t_j = T_w j / N_w`:
//!
//! ```text
//! λ_w Σ_{j<N_w} μ([g^s, t_j]) + λ_v Σ_{j<N_w} σ²([g^s, t_j])
//! ```
//!
//! The map is evaluated in `f64` at the current goal and enters the OCP through its
//! second-order Taylor model ([`MapValue::taylor`](crate::tilt::MapValue::taylor)), which
//! carries its exact gradient and Hessian into the solver's dual numbers.
//!
//! Parameters `θ = [g^m_x, g^m_y]`: the multirotor's last goal.
//!
//! The OCP ([`CarrierOcp`]) is generic over its [`Carrier`]: the paper's unicycle (state `[p_x, p_y, ψ]`,
//! input `[v, ω]`, the default) or the surface vessel at sea
//! ([`UsvPlatformOcp`](super::UsvPlatformOcp): state `[x_n, y_n, ψ, u, v, r]`, input
//! `[X, N]`). Either way `q_k` is the state's first two entries and the cost is the one
//! above.

use std::rc::Rc;

use solver::{Bounds, OcpDims, OcpModel, Scalar};

use super::weighted;
use crate::models::Carrier;
use crate::models::carrier::NU;
use crate::models::unicycle::{NX, Unicycle};
use crate::sea::heading::HeadingMap;
use crate::tilt::TiltMap;

/// Number of goal variables.
pub const NP: usize = 2;
/// Width of a stage's variables `(x, u, g^s)` on the unicycle.
pub const NZ: usize = NX + NU + NP;

/// Diagonal weights of the platform OCP.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PlatformWeights {
    /// Position tracking `Q_s`.
    pub q: [f64; 2],
    /// Input `R_s` on `[v, ω]`.
    pub r: [f64; NU],
    /// Goal coupling `W_s`.
    pub w: [f64; NP],
}

impl Default for PlatformWeights {
    /// The validated weights of MODEL.md §5.4.
    fn default() -> Self {
        Self {
            q: [10.0, 10.0],
            r: [1.0, 0.01],
            w: [100.0, 100.0],
        }
    }
}

/// The platform's OCP on the unicycle (MODEL.md §5).
pub type PlatformOcp = CarrierOcp<Unicycle>;

/// The platform's OCP on the carrier `C` ([`PlatformOcp`] on the unicycle,
/// [`UsvPlatformOcp`](super::UsvPlatformOcp) on the vessel).
#[derive(Debug, Clone)]
pub struct CarrierOcp<C: Carrier> {
    /// Carrier model.
    pub model: C,
    /// Horizon `N_s`.
    pub horizon: usize,
    /// Step `δ_s`, s.
    pub dt_secs: f64,
    /// Weights.
    pub weights: PlatformWeights,
    /// The tilt map of the goal's cost (none: `cooperative`).
    pub map: Option<Rc<dyn TiltMap>>,
    /// `λ_w`, weight of the mean tilt term, rad⁻².
    pub lambda_w: f64,
    /// `λ_v`, weight of the variance term, rad⁻⁴.
    pub lambda_v: f64,
    /// `N_w`, phases sampled over one period.
    pub n_w: usize,
    /// Lower bounds of the goal (the arena, or the GP's data box).
    pub goal_lb: [f64; NP],
    /// Upper bounds of the goal.
    pub goal_ub: [f64; NP],
    /// At sea: the heading map and its weight, the cost `(λ_h/N) Σ_{k=1..N} f̂(ψ_k)`
    /// (none: no heading term, MODEL.md §5).
    pub heading: Option<HeadingTerm>,
}

/// The platform's heading term at sea ([`HeadingMap`]): where the deck moves least is
/// how the vessel lies to the waves.
#[derive(Debug, Clone)]
pub struct HeadingTerm {
    /// `f̂(ψ)`, rad².
    pub map: Rc<HeadingMap>,
    /// `λ_h`, 1/rad².
    pub lambda: f64,
}

impl<C: Carrier> CarrierOcp<C> {
    /// The heading term's cost at one stage's heading `ψ` (`λ_h/N f̂(ψ)`; zero without).
    fn heading_cost<T: Scalar>(&self, heading_rad: T) -> T {
        match &self.heading {
            Some(h) if h.lambda != 0.0 => {
                h.map.value(heading_rad) * (h.lambda / self.horizon.max(1) as f64)
            }
            _ => T::zero(),
        }
    }
}

impl Default for CarrierOcp<Unicycle> {
    /// MODEL.md §5's defaults: `N_s = 20`, `δ_s = 0.1 s`, MODEL.md §5.4's weights, no map, the arena
    /// as the goal box.
    fn default() -> Self {
        Self {
            model: Unicycle::default(),
            horizon: 20,
            dt_secs: 0.1,
            weights: PlatformWeights::default(),
            map: None,
            lambda_w: 0.0,
            lambda_v: 0.0,
            n_w: 10,
            goal_lb: [-1.5, -1.5],
            goal_ub: [1.5, 1.5],
            heading: None,
        }
    }
}

impl<C: Carrier> CarrierOcp<C> {
    /// Width of a stage's variables `(x, u, g^s)`.
    pub const NZ: usize = C::NX + NU + NP;

    /// Box bounds: the carrier's state box (the arena), its input limits, the goal box.
    #[must_use]
    pub fn bounds(&self) -> Bounds {
        let (xl, xu) = self.model.state_box();
        let (ul, uu) = self.model.input_box();
        Bounds::unbounded(&self.dims())
            .with_state_bounds(&xl, &xu)
            .with_input_bounds(&ul, &uu)
            .with_global_bounds(&self.goal_lb, &self.goal_ub)
    }

    /// The map cost `N_w (λ_w mean_j μ + λ_v mean_j σ²)` at `q` with its derivatives
    /// (the one shared implementation, `mpc::map_cost`).
    #[must_use]
    pub fn map_cost(&self, q: [f64; 2]) -> crate::tilt::MapValue {
        super::map_cost(
            self.map.as_deref(),
            self.lambda_w,
            self.lambda_v,
            self.n_w,
            q,
        )
    }
}

impl<C: Carrier> OcpModel for CarrierOcp<C> {
    fn dims(&self) -> OcpDims {
        OcpDims {
            horizon: self.horizon,
            nx: C::NX,
            nu: NU,
            np: NP,
            n_param: 2,
            nr: 2 + NU,
            nr_terminal: 2,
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

    /// The RK4 step's Jacobian in closed form where the carrier has one
    /// ([`Unicycle::step_jacobian`]); the goal columns stay zero.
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
            .step_jacobian(x, u, self.dt_secs, x_next, jac, Self::NZ)
    }

    /// `λᵀ∇²f` in closed form where the carrier has one ([`Unicycle::step_hessian`]);
    /// the goal rows and columns get nothing (the dynamics do not depend on the goal).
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
            .step_hessian(x, u, self.dt_secs, lambda, hess, Self::NZ)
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
            r[..2].fill(T::zero());
        } else {
            weighted(&self.weights.q, &x[..2], p, &mut r[..2]);
        }
        let zero = [T::zero(); NU];
        weighted(&self.weights.r, u, &zero, &mut r[2..]);
    }

    /// Weighted differences (and, for the multirotor, the piecewise-affine soft speed
    /// limit): the exact Hessian of `½‖r‖²` is `J_rᵀJ_r`.
    fn residuals_affine(&self) -> bool {
        true
    }

    fn stage_cost<T: Scalar>(&self, k: usize, x: &[T], _u: &[T], _p: &[T], _th: &[f64]) -> T {
        if k == 0 {
            T::zero()
        } else {
            self.heading_cost(x[2])
        }
    }

    fn terminal_residual<T: Scalar>(&self, x: &[T], p: &[T], _th: &[f64], r: &mut [T]) {
        weighted(&self.weights.q, &x[..2], p, r);
    }

    fn terminal_cost<T: Scalar>(&self, x: &[T], _p: &[T], _th: &[f64]) -> T {
        self.heading_cost(x[2])
    }

    fn global_residual<T: Scalar>(&self, p: &[T], th: &[f64], r: &mut [T]) {
        let target = [T::from(th[0]), T::from(th[1])];
        weighted(&self.weights.w, p, &target, r);
    }

    fn global_cost<T: Scalar>(&self, p: &[T], _th: &[f64]) -> T {
        super::map_term(
            self.map.as_deref(),
            self.lambda_w,
            self.lambda_v,
            self.n_w,
            p,
        )
    }
}
