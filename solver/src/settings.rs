//! Solver settings: one struct, one `Default`, one `validate`.

use std::time::Duration;

use crate::error::SettingsError;

/// Which Hessian of the Lagrangian the QP subproblems use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum HessianMode {
    /// `J_rᵀJ_r + ∇²l`: Gauss-Newton for the least-squares residuals, exact second
    /// derivatives for the general cost terms, no constraint curvature.
    #[default]
    GaussNewton,
    /// The exact Hessian of the Lagrangian, `∇²(½‖r‖² + l + λᵀf + νᵀg)`, with inertia
    /// correction when the QP is not convex on the constraint null space.
    Exact,
    /// Gauss-Newton while it converges fast, then exact: a converged solve switches to
    /// [`Self::Exact`] for the rest of the solve at the first iteration whose previous step
    /// reduced the scaled KKT residual by less than [`Settings::hybrid_contraction`]
    /// (Gauss-Newton converges linearly, at a rate set by the curvature it leaves out; the
    /// exact Hessian converges quadratically but costs more per iteration). A real-time
    /// iteration is one Gauss-Newton step.
    Hybrid,
}

/// Which factorisation of the KKT matrix.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LinearSolver {
    /// The stage-structured LDLᵀ ([`crate::kkt::StagewiseLdlt`]): one dense panel per
    /// stage, read directly from the stage blocks.
    #[default]
    Stagewise,
    /// The banded-plus-border LDLᵀ ([`crate::kkt::BandedLdlt`]).
    Banded,
    /// faer's supernodal sparse LDLᵀ.
    FaerSupernodal,
    /// faer's simplicial sparse LDLᵀ.
    FaerSimplicial,
}

/// How each call starts from the previous solution.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum WarmStart {
    /// Shift the previous trajectory by one stage (MPC): `x_k ← x_{k+1}`, `u_k ← u_{k+1}`,
    /// the last stage repeated; multipliers likewise.
    #[default]
    Shift,
    /// Start from the previous solution as it is.
    Keep,
}

/// Settings of the SQP and its interior-point QP solver.
#[derive(Debug, Clone, PartialEq)]
pub struct Settings {
    /// Hessian approximation.
    pub hessian: HessianMode,
    /// Warm start of each call from the previous one.
    pub warm_start: WarmStart,
    /// Tolerance on the scaled KKT residual for [`Status::Converged`](crate::Status).
    pub tol: f64,
    /// Maximum SQP iterations of [`Solver::solve`](crate::Solver::solve).
    pub max_iter: usize,
    /// Wall-time limit of one call (checked between iterations and inside the QP).
    pub max_time: Option<Duration>,
    /// Tolerance of the QP subproblem's residuals and complementarity.
    pub qp_tol: f64,
    /// Tolerance of the QP of a real-time iteration (relative residuals and
    /// complementarity, no absolute floor): one SQP step's QP needs no more accuracy than
    /// its linearisation has, and the next call re-linearises anyway (see
    /// `docs/DECISIONS.md` for the default 1e-5).
    pub rti_qp_tol: f64,
    /// Maximum interior-point iterations per QP.
    pub qp_max_iter: usize,
    /// Smallest fraction to the boundary of the interior-point steps, in (0, 1): the step
    /// of an iteration with average complementarity `μ` uses `max(qp_step_fraction, 1 − μ)`.
    pub qp_step_fraction: f64,
    /// How a QP without a warm start begins. `Some(μ0)`: at the step zero with every slack
    /// the distance to its bound (at least 0.1) and every multiplier `μ0 / s` (HPIPM's cold
    /// start), falling back to the least-squares start if that does not end solved; `None`:
    /// the least-squares start (`Σ = I`, shifted into the interior), one factorisation more.
    pub qp_start_mu: Option<f64>,
    /// Static regularisation added to the primal diagonal of the KKT matrix.
    pub static_reg_primal: f64,
    /// Static regularisation subtracted from the dual diagonal of the KKT matrix.
    pub static_reg_dual: f64,
    /// Dynamic regularisation: a pivot of the wrong sign or smaller than this is replaced.
    pub dynamic_reg_eps: f64,
    /// Dynamic regularisation: the value a replaced pivot takes (with its expected sign).
    pub dynamic_reg_delta: f64,
    /// Iterative-refinement steps of the corrector's KKT solve (default none: the interior
    /// point recomputes exact residuals every iteration; the least-squares start and
    /// equality-only QPs take at least two).
    pub refine_max_iter: usize,
    /// Iterative refinement stops when the residual is below this, relative to the rhs.
    pub refine_tol: f64,
    /// First primal shift tried by the inertia correction (exact Hessian).
    pub inertia_shift_init: f64,
    /// Largest primal shift the inertia correction may reach.
    pub inertia_shift_max: f64,
    /// Check the inertia under [`HessianMode::GaussNewton`] (and Hybrid's Gauss-Newton
    /// iterations) too. `J_rᵀJ_r` is positive semidefinite, but the exact `∇²l` of a
    /// general cost term need not be (a learned map's curvature): without the check the
    /// factorisation forces its pivots' signs and the QP step is meaningless. Off by
    /// default (the check counts pivots, and its shifts change a non-convex QP's step).
    pub gauss_newton_inertia_check: bool,
    /// [`HessianMode::Hybrid`]: the largest ratio `res_k / res_{k−1}` of successive scaled
    /// KKT residuals that keeps Gauss-Newton, in (0, 1).
    pub hybrid_contraction: f64,
    /// Armijo sufficient-decrease constant of the merit line search, in (0, 1).
    pub armijo: f64,
    /// Backtracking factor of the merit line search, in (0, 1).
    pub backtrack: f64,
    /// Smallest step of the line search before the solve stops with numerical failure.
    pub min_step: f64,
    /// KKT factorisation backend (fixed at set-up).
    pub linear_solver: LinearSolver,
    /// Warm-start each QP after the first from the current multipliers (step zero, slacks
    /// `b` and multipliers floored at 1e-2) instead of the least-squares start; a QP that
    /// does not end solved from it is solved again from the least-squares start.
    pub qp_warm_start: bool,
}

impl Default for Settings {
    fn default() -> Self {
        Self {
            hessian: HessianMode::GaussNewton,
            warm_start: WarmStart::Shift,
            tol: 1e-8,
            max_iter: 100,
            max_time: None,
            qp_tol: 1e-10,
            rti_qp_tol: 1e-5,
            qp_max_iter: 50,
            qp_step_fraction: 0.995,
            qp_start_mu: Some(1.0),
            static_reg_primal: 1e-9,
            static_reg_dual: 1e-9,
            dynamic_reg_eps: 1e-13,
            dynamic_reg_delta: 1e-7,
            refine_max_iter: 0,
            refine_tol: 1e-12,
            inertia_shift_init: 1e-4,
            inertia_shift_max: 1e8,
            gauss_newton_inertia_check: false,
            hybrid_contraction: 0.25,
            armijo: 1e-4,
            backtrack: 0.5,
            min_step: 1e-10,
            linear_solver: LinearSolver::Stagewise,
            qp_warm_start: true,
        }
    }
}

impl Settings {
    /// Sets the Hessian mode.
    ///
    /// ```
    /// use dmpc_solver::{HessianMode, Settings};
    /// let s = Settings::default().with_hessian(HessianMode::Exact);
    /// assert_eq!(s.hessian, HessianMode::Exact);
    /// ```
    #[must_use]
    pub fn with_hessian(mut self, hessian: HessianMode) -> Self {
        self.hessian = hessian;
        self
    }

    /// Sets the SQP iteration limit.
    #[must_use]
    pub fn with_max_iter(mut self, max_iter: usize) -> Self {
        self.max_iter = max_iter;
        self
    }

    /// Sets the KKT tolerance.
    #[must_use]
    pub fn with_tol(mut self, tol: f64) -> Self {
        self.tol = tol;
        self
    }

    /// Sets the wall-time limit.
    #[must_use]
    pub fn with_max_time(mut self, max_time: Duration) -> Self {
        self.max_time = Some(max_time);
        self
    }

    /// Sets the warm-start policy.
    #[must_use]
    pub fn with_warm_start(mut self, warm_start: WarmStart) -> Self {
        self.warm_start = warm_start;
        self
    }

    /// Checks every numeric range.
    ///
    /// # Errors
    /// [`SettingsError::OutOfRange`] naming the first bad field.
    ///
    /// ```
    /// use dmpc_solver::Settings;
    /// assert!(Settings::default().validate().is_ok());
    /// assert!(Settings { tol: -1.0, ..Settings::default() }.validate().is_err());
    /// ```
    pub fn validate(&self) -> Result<(), SettingsError> {
        fn positive(name: &'static str, value: f64) -> Result<(), SettingsError> {
            if value > 0.0 && value.is_finite() {
                Ok(())
            } else {
                Err(SettingsError::OutOfRange {
                    name,
                    value,
                    expected: "finite and > 0",
                })
            }
        }
        fn non_negative(name: &'static str, value: f64) -> Result<(), SettingsError> {
            if value >= 0.0 && value.is_finite() {
                Ok(())
            } else {
                Err(SettingsError::OutOfRange {
                    name,
                    value,
                    expected: "finite and >= 0",
                })
            }
        }
        fn open_unit(name: &'static str, value: f64) -> Result<(), SettingsError> {
            if value > 0.0 && value < 1.0 {
                Ok(())
            } else {
                Err(SettingsError::OutOfRange {
                    name,
                    value,
                    expected: "in (0, 1)",
                })
            }
        }
        fn at_least_one(name: &'static str, value: usize) -> Result<(), SettingsError> {
            if value >= 1 {
                Ok(())
            } else {
                Err(SettingsError::OutOfRange {
                    name,
                    value: value as f64,
                    expected: ">= 1",
                })
            }
        }
        positive("tol", self.tol)?;
        positive("qp_tol", self.qp_tol)?;
        positive("rti_qp_tol", self.rti_qp_tol)?;
        at_least_one("max_iter", self.max_iter)?;
        at_least_one("qp_max_iter", self.qp_max_iter)?;
        open_unit("qp_step_fraction", self.qp_step_fraction)?;
        if let Some(mu0) = self.qp_start_mu {
            positive("qp_start_mu", mu0)?;
        }
        non_negative("static_reg_primal", self.static_reg_primal)?;
        positive("static_reg_dual", self.static_reg_dual)?;
        positive("dynamic_reg_eps", self.dynamic_reg_eps)?;
        positive("dynamic_reg_delta", self.dynamic_reg_delta)?;
        positive("refine_tol", self.refine_tol)?;
        positive("inertia_shift_init", self.inertia_shift_init)?;
        positive("inertia_shift_max", self.inertia_shift_max)?;
        if self.inertia_shift_max < self.inertia_shift_init {
            return Err(SettingsError::OutOfRange {
                name: "inertia_shift_max",
                value: self.inertia_shift_max,
                expected: ">= inertia_shift_init",
            });
        }
        open_unit("hybrid_contraction", self.hybrid_contraction)?;
        open_unit("armijo", self.armijo)?;
        open_unit("backtrack", self.backtrack)?;
        open_unit("min_step", self.min_step)?;
        if let Some(t) = self.max_time
            && t.is_zero()
        {
            return Err(SettingsError::OutOfRange {
                name: "max_time",
                value: 0.0,
                expected: "> 0 s",
            });
        }
        Ok(())
    }
}
