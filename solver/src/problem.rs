//! The multiple-shooting optimal-control problem as the user writes it.
//!
//! With stages `k = 0..N-1`, states `x_k ∈ R^nx`, inputs `u_k ∈ R^nu`, global decision
//! variables `p ∈ R^np` shared by every stage, and parameters `θ` fixed within a solve:
//!
//! ```text
//! min  Σ_k [ ½‖r_k(x_k,u_k,p)‖² + l_k(x_k,u_k,p) ] + ½‖r_N(x_N,p)‖² + l_N(x_N,p)
//!      + ½‖r_p(p)‖² + l_p(p)
//! s.t. x_0 = x̄_0,   x_{k+1} = f_k(x_k, u_k, p),
//!      g_k(x_k, u_k, p) ≤ 0,   g_N(x_N, p) ≤ 0,
//!      x_lb ≤ x_k ≤ x_ub,  u_lb ≤ u_k ≤ u_ub,  p_lb ≤ p ≤ p_ub.
//! ```
//!
//! The least-squares residuals `r` get a Gauss-Newton Hessian in
//! [`HessianMode::GaussNewton`](crate::HessianMode); the general terms `l` always get their
//! exact second derivatives. A model is written once, generic over the scalar type, so that
//! [`AutoDiff`](crate::AutoDiff) can take its exact derivatives with dual numbers.

use num_dual::DualNum;

use crate::error::{ProblemError, VarKind};

/// The scalar type a model is written over: `f64`, or a dual number of it.
pub trait Scalar: DualNum<Primitive = f64> + Copy {}
impl<T: DualNum<Primitive = f64> + Copy> Scalar for T {}

/// Sizes of an OCP.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct OcpDims {
    /// Number of stages N (≥ 1).
    pub horizon: usize,
    /// State dimension.
    pub nx: usize,
    /// Input dimension.
    pub nu: usize,
    /// Number of global decision variables p.
    pub np: usize,
    /// Number of model parameters θ (changeable every call).
    pub n_param: usize,
    /// Least-squares residuals per stage, `r_k`.
    pub nr: usize,
    /// Least-squares residuals of the terminal stage, `r_N`.
    pub nr_terminal: usize,
    /// Least-squares residuals of the global cost, `r_p`.
    pub nr_global: usize,
    /// Path inequalities per stage `g_k ≤ 0`.
    pub ng: usize,
    /// Terminal inequalities `g_N ≤ 0`.
    pub ng_terminal: usize,
}

impl OcpDims {
    /// Width of one stage's variable vector `z = (x, u, p)`.
    #[must_use]
    pub fn nz(&self) -> usize {
        self.nx + self.nu + self.np
    }
}

/// A multiple-shooting OCP written once, generic over the scalar type.
///
/// Every function receives the stage index `k`, the stage's variables and the parameter
/// vector `param` (length [`OcpDims::n_param`]). Functions with default bodies describe
/// absent terms.
pub trait OcpModel {
    /// Problem sizes.
    fn dims(&self) -> OcpDims;

    /// Discrete dynamics `x_next = f_k(x, u, p)`.
    fn dynamics<T: Scalar>(
        &self,
        k: usize,
        x: &[T],
        u: &[T],
        p: &[T],
        param: &[f64],
        x_next: &mut [T],
    );

    /// Optionally, the dynamics' value and first derivatives by hand: writes
    /// `x_next = f_k(x, u, p)` and `jac = ∂f_k/∂z`, `nx × nz` row-major over `z = (x, u, p)`
    /// (the caller zeroes it first), and returns `true`. The default returns `false`, and
    /// [`crate::AutoDiff`] differentiates [`Self::dynamics`] instead. Exact second
    /// derivatives (exact-Hessian mode) come from [`Self::dynamics_hessian`] where the
    /// model has it, else from [`Self::dynamics`]. A model that overrides this must agree
    /// with [`Self::dynamics`] (check it against dual numbers or [`crate::fd`] in a test).
    #[allow(clippy::too_many_arguments)]
    fn dynamics_jacobian(
        &self,
        k: usize,
        x: &[f64],
        u: &[f64],
        p: &[f64],
        param: &[f64],
        x_next: &mut [f64],
        jac: &mut [f64],
    ) -> bool {
        let _ = (k, x, u, p, param, x_next, jac);
        false
    }

    /// Optionally, the dynamics' second derivatives by hand: adds
    /// `Σ_j λ_j ∇²_z f_{k,j}(z)` to `hess` (`nz × nz`, row-major, both triangles) and
    /// returns `true`. Used in exact-Hessian mode only, and only together with
    /// [`Self::dynamics_jacobian`]; the default returns `false`, and [`crate::AutoDiff`]
    /// takes the second derivatives of [`Self::dynamics`] by dual numbers instead. A model
    /// that overrides this must agree with [`Self::dynamics`] (check it in a test).
    #[allow(clippy::too_many_arguments)]
    fn dynamics_hessian(
        &self,
        k: usize,
        x: &[f64],
        u: &[f64],
        p: &[f64],
        param: &[f64],
        lambda: &[f64],
        hess: &mut [f64],
    ) -> bool {
        let _ = (k, x, u, p, param, lambda, hess);
        false
    }

    /// `true` when every least-squares residual (`r_k`, `r_N`, `r_p`) is affine in its
    /// variables, or piecewise affine (a soft limit `max(0, v − v_max)`): then the exact
    /// Hessian of `½‖r‖²` is `J_rᵀJ_r` wherever it exists, and the exact-Hessian mode of
    /// [`crate::AutoDiff`] takes it from the first-order pass instead of a second-order
    /// pass over the residuals (acados's `LINEAR_LS` cost, declared rather than detected).
    /// The default, `false`, is always correct; `true` for a curved residual drops its
    /// `Σ r_j ∇²r_j` from the exact Hessian (Gauss-Newton on that term).
    fn residuals_affine(&self) -> bool {
        false
    }

    /// Least-squares stage residual `r_k(x, u, p)` (length `nr`); the cost is `½‖r_k‖²`.
    fn stage_residual<T: Scalar>(
        &self,
        k: usize,
        x: &[T],
        u: &[T],
        p: &[T],
        param: &[f64],
        r: &mut [T],
    ) {
        let _ = (k, x, u, p, param, r);
    }

    /// General stage cost `l_k(x, u, p)`, differentiated exactly twice in every mode.
    fn stage_cost<T: Scalar>(&self, k: usize, x: &[T], u: &[T], p: &[T], param: &[f64]) -> T {
        let _ = (k, x, u, p, param);
        T::zero()
    }

    /// Path inequalities `g_k(x, u, p) ≤ 0` (length `ng`).
    fn path_constraints<T: Scalar>(
        &self,
        k: usize,
        x: &[T],
        u: &[T],
        p: &[T],
        param: &[f64],
        g: &mut [T],
    ) {
        let _ = (k, x, u, p, param, g);
    }

    /// Terminal least-squares residual `r_N(x_N, p)` (length `nr_terminal`).
    fn terminal_residual<T: Scalar>(&self, x: &[T], p: &[T], param: &[f64], r: &mut [T]) {
        let _ = (x, p, param, r);
    }

    /// General terminal cost `l_N(x_N, p)`.
    fn terminal_cost<T: Scalar>(&self, x: &[T], p: &[T], param: &[f64]) -> T {
        let _ = (x, p, param);
        T::zero()
    }

    /// Terminal inequalities `g_N(x_N, p) ≤ 0` (length `ng_terminal`).
    fn terminal_constraints<T: Scalar>(&self, x: &[T], p: &[T], param: &[f64], g: &mut [T]) {
        let _ = (x, p, param, g);
    }

    /// Least-squares residual on the global variables alone, `r_p(p)` (length `nr_global`).
    fn global_residual<T: Scalar>(&self, p: &[T], param: &[f64], r: &mut [T]) {
        let _ = (p, param, r);
    }

    /// General cost on the global variables alone, `l_p(p)`.
    fn global_cost<T: Scalar>(&self, p: &[T], param: &[f64]) -> T {
        let _ = (p, param);
        T::zero()
    }
}

/// Box bounds on every stage's states and inputs and on the global variables.
///
/// `x_lb[k]`, `x_ub[k]` for `k = 0..=N` (stage 0 only checks the initial state), `u_lb[k]`,
/// `u_ub[k]` for `k = 0..N`. Infinite entries mean "unbounded"; which entries are finite is
/// fixed when a solver is built, the values may change every call (trust regions).
#[derive(Debug, Clone, PartialEq)]
pub struct Bounds {
    /// Lower state bounds per stage, `(N+1) × nx`.
    pub x_lb: Vec<Vec<f64>>,
    /// Upper state bounds per stage.
    pub x_ub: Vec<Vec<f64>>,
    /// Lower input bounds per stage, `N × nu`.
    pub u_lb: Vec<Vec<f64>>,
    /// Upper input bounds per stage.
    pub u_ub: Vec<Vec<f64>>,
    /// Lower bounds on `p`.
    pub p_lb: Vec<f64>,
    /// Upper bounds on `p`.
    pub p_ub: Vec<f64>,
}

impl Bounds {
    /// No bounds at all.
    ///
    /// ```
    /// use dmpc_solver::{Bounds, OcpDims};
    /// let dims = OcpDims { horizon: 3, nx: 2, nu: 1, ..Default::default() };
    /// let b = Bounds::unbounded(&dims);
    /// assert_eq!(b.x_lb.len(), 4);
    /// ```
    #[must_use]
    pub fn unbounded(dims: &OcpDims) -> Self {
        let inf = f64::INFINITY;
        Self {
            x_lb: vec![vec![-inf; dims.nx]; dims.horizon + 1],
            x_ub: vec![vec![inf; dims.nx]; dims.horizon + 1],
            u_lb: vec![vec![-inf; dims.nu]; dims.horizon],
            u_ub: vec![vec![inf; dims.nu]; dims.horizon],
            p_lb: vec![-inf; dims.np],
            p_ub: vec![inf; dims.np],
        }
    }

    /// The same state bounds at every stage.
    #[must_use]
    pub fn with_state_bounds(mut self, lb: &[f64], ub: &[f64]) -> Self {
        for k in 0..self.x_lb.len() {
            self.x_lb[k] = lb.to_vec();
            self.x_ub[k] = ub.to_vec();
        }
        self
    }

    /// The same input bounds at every stage.
    #[must_use]
    pub fn with_input_bounds(mut self, lb: &[f64], ub: &[f64]) -> Self {
        for k in 0..self.u_lb.len() {
            self.u_lb[k] = lb.to_vec();
            self.u_ub[k] = ub.to_vec();
        }
        self
    }

    /// Bounds on the global variables.
    #[must_use]
    pub fn with_global_bounds(mut self, lb: &[f64], ub: &[f64]) -> Self {
        self.p_lb = lb.to_vec();
        self.p_ub = ub.to_vec();
        self
    }

    /// Checks dimensions and consistency (`lb ≤ ub`, no NaN), naming the offending entry.
    ///
    /// # Errors
    /// [`ProblemError::Dimension`] or [`ProblemError::InconsistentBounds`].
    pub fn validate(&self, dims: &OcpDims) -> Result<(), ProblemError> {
        let n = dims.horizon;
        check_len("x_lb (stages)", n + 1, self.x_lb.len())?;
        check_len("x_ub (stages)", n + 1, self.x_ub.len())?;
        check_len("u_lb (stages)", n, self.u_lb.len())?;
        check_len("u_ub (stages)", n, self.u_ub.len())?;
        for k in 0..=n {
            check_len("x_lb", dims.nx, self.x_lb[k].len())?;
            check_len("x_ub", dims.nx, self.x_ub[k].len())?;
            check_pairs(VarKind::State, k, &self.x_lb[k], &self.x_ub[k])?;
        }
        for k in 0..n {
            check_len("u_lb", dims.nu, self.u_lb[k].len())?;
            check_len("u_ub", dims.nu, self.u_ub[k].len())?;
            check_pairs(VarKind::Input, k, &self.u_lb[k], &self.u_ub[k])?;
        }
        check_len("p_lb", dims.np, self.p_lb.len())?;
        check_len("p_ub", dims.np, self.p_ub.len())?;
        check_pairs(VarKind::Global, 0, &self.p_lb, &self.p_ub)
    }
}

pub(crate) fn check_len(
    what: &'static str,
    expected: usize,
    got: usize,
) -> Result<(), ProblemError> {
    if expected == got {
        Ok(())
    } else {
        Err(ProblemError::Dimension {
            what,
            expected,
            got,
        })
    }
}

fn check_pairs(kind: VarKind, stage: usize, lb: &[f64], ub: &[f64]) -> Result<(), ProblemError> {
    for (index, (&lower, &upper)) in lb.iter().zip(ub).enumerate() {
        if !bounds_consistent(lower, upper) {
            return Err(ProblemError::InconsistentBounds {
                kind,
                stage,
                index,
                lower,
                upper,
            });
        }
    }
    Ok(())
}

/// `lower ≤ upper`, neither NaN, lower not `+∞` and upper not `−∞`.
pub(crate) fn bounds_consistent(lower: f64, upper: f64) -> bool {
    let ordered = matches!(
        lower.partial_cmp(&upper),
        Some(std::cmp::Ordering::Less | std::cmp::Ordering::Equal)
    );
    ordered && lower < f64::INFINITY && upper > f64::NEG_INFINITY
}

/// Checks that every entry is finite, naming the first that is not.
pub(crate) fn check_finite(
    what: &'static str,
    kind: VarKind,
    stage: usize,
    values: &[f64],
) -> Result<(), ProblemError> {
    match values.iter().position(|v| !v.is_finite()) {
        None => Ok(()),
        Some(index) => Err(ProblemError::NonFinite {
            what,
            kind,
            stage,
            index,
            value: values[index],
        }),
    }
}
