//! What the solver consumes: values and derivatives of each stage, written into
//! preallocated buffers. [`AutoDiff`](crate::AutoDiff) provides them for any
//! [`OcpModel`](crate::OcpModel); hand-written derivatives may implement
//! [`OcpFunctions`] directly and are checked with [`crate::fd`].

use crate::error::EvalError;
use crate::problem::OcpDims;
use crate::settings::HessianMode;

/// Which part of the problem an evaluation refers to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stage {
    /// Stage `k` in `0..N`: dynamics, stage cost and path constraints of `(x_k, u_k, p)`.
    Path(usize),
    /// The terminal stage: cost and constraints of `(x_N, p)`.
    Terminal,
    /// The cost on `p` alone.
    Global,
}

impl Stage {
    /// The stage number used in error messages: `k`, `N` for the terminal, `N + 1` for global.
    #[must_use]
    pub fn index(self, horizon: usize) -> usize {
        match self {
            Self::Path(k) => k,
            Self::Terminal => horizon,
            Self::Global => horizon + 1,
        }
    }
}

/// One stage's evaluation, in the stage variable vector `z = (x, u, p)` of width `nz`.
///
/// Matrices are dense and row-major. For the terminal stage the `u` columns are zero and
/// there are no dynamics; for the global stage only the `p` columns are used.
#[derive(Debug, Clone, PartialEq)]
pub struct StageEval {
    /// Width of `z`.
    pub nz: usize,
    /// Dynamics value `f_k(z)` (length nx; empty outside path stages).
    pub f: Vec<f64>,
    /// Dynamics Jacobian `∂f/∂z`, nx × nz.
    pub jac_f: Vec<f64>,
    /// Cost value `½‖r‖² + l`.
    pub cost: f64,
    /// Cost gradient `∂(½‖r‖² + l)/∂z`.
    pub grad: Vec<f64>,
    /// Lagrangian Hessian approximation, nz × nz (see [`HessianMode`]).
    pub hess: Vec<f64>,
    /// Inequality values `g(z)` (must be ≤ 0).
    pub g: Vec<f64>,
    /// Inequality Jacobian `∂g/∂z`, ng × nz.
    pub jac_g: Vec<f64>,
}

impl StageEval {
    /// Zeroed buffers for a stage with `nf` dynamics rows and `ng` inequalities.
    #[must_use]
    pub fn new(nz: usize, nf: usize, ng: usize) -> Self {
        Self {
            nz,
            f: vec![0.0; nf],
            jac_f: vec![0.0; nf * nz],
            cost: 0.0,
            grad: vec![0.0; nz],
            hess: vec![0.0; nz * nz],
            g: vec![0.0; ng],
            jac_g: vec![0.0; ng * nz],
        }
    }

    /// Buffers sized for `stage` of a problem with `dims`.
    #[must_use]
    pub fn for_stage(dims: &OcpDims, stage: Stage) -> Self {
        match stage {
            Stage::Path(_) => Self::new(dims.nz(), dims.nx, dims.ng),
            Stage::Terminal => Self::new(dims.nz(), 0, dims.ng_terminal),
            Stage::Global => Self::new(dims.nz(), 0, 0),
        }
    }
}

/// Multipliers that weight the constraint curvature in the exact Hessian.
#[derive(Debug, Clone, Copy)]
pub struct HessianRequest<'a> {
    /// Which Hessian to form.
    pub mode: HessianMode,
    /// Multipliers `λ_{k+1}` of the dynamics `f_k(z) − x_{k+1} = 0` (length nx, path stages).
    pub lambda: &'a [f64],
    /// Multipliers `ν ≥ 0` of the inequalities `g(z) ≤ 0`.
    pub nu: &'a [f64],
}

/// Values and derivatives of an OCP's stages.
pub trait OcpFunctions {
    /// Problem sizes.
    fn dims(&self) -> OcpDims;

    /// Writes `f`, `cost` and `g` of `stage` at `z = (x, u, p)`.
    ///
    /// # Errors
    /// [`EvalError`] when a value is not finite.
    fn values(
        &mut self,
        stage: Stage,
        z: &[f64],
        param: &[f64],
        out: &mut StageEval,
    ) -> Result<(), EvalError>;

    /// Writes everything in `out`: values, Jacobians, cost gradient and the Hessian of
    /// `½‖r‖² + l + λᵀf + νᵀg` (exact) or `J_rᵀJ_r + ∇²l` (Gauss-Newton).
    ///
    /// # Errors
    /// [`EvalError`] when a value or derivative is not finite.
    fn derivatives(
        &mut self,
        stage: Stage,
        z: &[f64],
        param: &[f64],
        hessian: HessianRequest<'_>,
        out: &mut StageEval,
    ) -> Result<(), EvalError>;
}
