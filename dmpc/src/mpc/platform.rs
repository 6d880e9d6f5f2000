//! The platform's OCP (SPEC 7), horizon `N_s`, step `δ_s`, goal `g^s ∈ R²`:
//!
//! ```text
//! J^s = Σ_{k=1..N} (q_k − g^s)ᵀQ_s(q_k − g^s) + u_{k−1}ᵀR_s u_{k−1}
//!     + (g^s − g^m_xy)ᵀ W_s (g^s − g^m_xy)
//! ```
//!
//! Parameters `θ = [g^m_x, g^m_y]`: the multirotor's last goal.

use solver::{Bounds, OcpDims, OcpModel, Scalar};

use super::weighted;
use crate::models::unicycle::{NU, NX, Unicycle};

/// Number of goal variables.
pub const NP: usize = 2;
/// Width of a stage's variables `(x, u, g^s)`.
pub const NZ: usize = NX + NU + NP;

/// Diagonal weights of the platform OCP.
#[derive(Debug, Clone, PartialEq)]
pub struct PlatformWeights {
    /// Position tracking `Q_s`.
    pub q: [f64; 2],
    /// Input `R_s` on `[v, ω]`.
    pub r: [f64; NU],
    /// Goal coupling `W_s`.
    pub w: [f64; NP],
}

impl Default for PlatformWeights {
    /// The validated weights of SPEC 7.3.
    fn default() -> Self {
        Self {
            q: [10.0, 10.0],
            r: [1.0, 0.01],
            w: [100.0, 100.0],
        }
    }
}

/// The platform's OCP.
#[derive(Debug, Clone, PartialEq)]
pub struct PlatformOcp {
    /// Carrier model.
    pub model: Unicycle,
    /// Horizon `N_s`.
    pub horizon: usize,
    /// Step `δ_s`, s.
    pub dt_secs: f64,
    /// Weights.
    pub weights: PlatformWeights,
}

impl Default for PlatformOcp {
    fn default() -> Self {
        Self {
            model: Unicycle::default(),
            horizon: 20,
            dt_secs: 0.1,
            weights: PlatformWeights::default(),
        }
    }
}

impl PlatformOcp {
    /// Box bounds: arena, input limits, goal inside the arena.
    #[must_use]
    pub fn bounds(&self) -> Bounds {
        let (xl, xu) = self.model.state_bounds();
        let (ul, uu) = self.model.input_bounds();
        let a = self.model.arena_half_width;
        Bounds::unbounded(&self.dims())
            .with_state_bounds(&xl, &xu)
            .with_input_bounds(&ul, &uu)
            .with_global_bounds(&[-a, -a], &[a, a])
    }
}

impl OcpModel for PlatformOcp {
    fn dims(&self) -> OcpDims {
        OcpDims {
            horizon: self.horizon,
            nx: NX,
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

    fn terminal_residual<T: Scalar>(&self, x: &[T], p: &[T], _th: &[f64], r: &mut [T]) {
        weighted(&self.weights.q, &x[..2], p, r);
    }

    fn global_residual<T: Scalar>(&self, p: &[T], th: &[f64], r: &mut [T]) {
        let target = [T::from(th[0]), T::from(th[1])];
        weighted(&self.weights.w, p, &target, r);
    }
}
