//! Primal-dual interior-point method (Mehrotra predictor-corrector) for the QP subproblem
//!
//! ```text
//! min ½ dᵀH d + qᵀd   s.t.  E d + c = 0,   C d + s = b,  s ≥ 0
//! ```
//!
//! in the stage-interleaved KKT ordering of [`crate::kkt`]. With `Σ = S⁻¹Z` each Newton
//! step solves one system with `K = [H + CᵀΣC + ρI, Eᵀ; E, −δI]`, refined iteratively
//! against the matrix without the static regularisation `ρ, δ`; slack and inequality
//! multiplier steps follow from `Δs = −r_i − CΔd`, `Δz = S⁻¹(r_sz − ZΔs)`.

use std::time::Instant;

use crate::functions::StageEval;
use crate::kkt::{FactorError, KktFactor, KktLayout, KktParts, KktPattern};
use crate::settings::Settings;

/// The inequality rows of the QP: box rows on single variables, then general rows
/// (stage-major) from the path and terminal constraints.
#[derive(Debug, Clone, Default)]
pub struct Inequalities {
    /// KKT position of each box row's variable.
    pub box_pos: Vec<usize>,
    /// +1 for an upper bound (`d ≤ ub − w`), −1 for a lower bound.
    pub box_sign: Vec<f64>,
    /// Index of the box row's variable in the flat iterate `w = (x, u, p)`.
    pub box_flat: Vec<usize>,
    /// Stage of each general row.
    pub gen_stage: Vec<usize>,
    /// Row of each general row within its stage's `g`.
    pub gen_row: Vec<usize>,
    /// First general row of each stage (`N + 3` entries, the last = number of general rows).
    pub gen_start: Vec<usize>,
}

impl Inequalities {
    /// Number of box rows.
    #[must_use]
    pub fn n_box(&self) -> usize {
        self.box_pos.len()
    }

    /// Total number of inequality rows.
    #[must_use]
    pub fn len(&self) -> usize {
        self.box_pos.len() + self.gen_stage.len()
    }

    /// `true` without inequalities.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// Outcome of one QP solve.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum QpStatus {
    /// Residuals and complementarity below tolerance.
    #[default]
    Solved,
    /// Iteration limit.
    MaxIterations,
    /// Wall-time limit.
    MaxTime,
    /// A primal infeasibility certificate was found.
    Infeasible,
    /// The factorisation broke down.
    NumericalFailure,
}

/// What one QP solve reports.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct QpStats {
    /// Outcome.
    pub status: QpStatus,
    /// Interior-point iterations, over every start tried.
    pub iterations: usize,
    /// Dual residual `‖H d + q + Eᵀy + Cᵀz‖∞` (primal positions, with the inertia shift in
    /// `H`) of the last iterate checked.
    pub dual_residual: f64,
    /// Primal residual `max(‖E d + c‖∞, ‖C d + s − b‖∞)` of the last iterate checked.
    pub primal_residual: f64,
    /// Average complementarity `μ = sᵀz/m` of the last iterate checked.
    pub mu: f64,
    /// Primal shift of the inertia correction (0 if none).
    pub inertia_shift: f64,
    /// Dynamically regularised pivots, summed over the factorisations.
    pub dynamic_reg_count: usize,
    /// Time in assembly + numeric factorisation.
    pub time_factor: std::time::Duration,
    /// Time in solves and refinement.
    pub time_solve: std::time::Duration,
}

/// Absolute caps on the QP's termination residuals: the QP is solved when
///
/// ```text
/// ‖r_d‖∞ ≤ max(min(tol (1 + ‖q‖∞), dual), 1e-14 (1 + ‖q‖∞)),
/// ‖r_p‖∞ ≤ max(min(tol (1 + ‖(c, b)‖∞), primal), 1e-14 (1 + ‖(c, b)‖∞)),
/// μ ≤ tol  and  s_i z_i ≤ complementarity for every i,
/// ```
///
/// with `tol` the relative [`QpData::rel_tol`], `r_d` the dual and `r_p` the primal residual
/// of [`QpStats`]. `∞` leaves only the relative tolerance ([`Tolerances::NONE`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tolerances {
    /// Cap on the dual residual `‖H d + q + Eᵀy + Cᵀz‖∞`.
    pub dual: f64,
    /// Cap on the primal residual `max(‖E d + c‖∞, ‖C d + s − b‖∞)`.
    pub primal: f64,
    /// Cap on every complementarity product `s_i z_i`.
    pub complementarity: f64,
}

impl Tolerances {
    /// No absolute caps: the relative tolerance alone decides.
    pub const NONE: Self = Self {
        dual: f64::INFINITY,
        primal: f64::INFINITY,
        complementarity: f64::INFINITY,
    };
}

/// A warm start of the QP's multipliers (the primal step starts at zero and the slacks at
/// `b`, both pushed into the interior).
#[derive(Debug, Clone, Copy)]
pub struct QpWarmStart<'a> {
    /// Multipliers `y` of `E d + c = 0` in KKT order (read on the dual positions).
    pub y: &'a [f64],
    /// Multipliers `z ≥ 0` of `C d + s = b`, one per inequality row.
    pub z: &'a [f64],
}

/// The data of one QP, borrowed from the SQP.
#[derive(Debug)]
pub struct QpData<'a> {
    /// Layout of the unknowns.
    pub layout: &'a KktLayout,
    /// KKT pattern.
    pub pattern: &'a KktPattern,
    /// Stage evaluations: Hessians, Jacobians (`N` path, terminal, global).
    pub evals: &'a [StageEval],
    /// Inequality rows.
    pub ineq: &'a Inequalities,
    /// `[q; c]` in KKT order: the cost gradient `q` on the primal positions, the dynamics
    /// defects `c` (of `E d + c = 0`) on the dual positions.
    pub gradient_defects: &'a [f64],
    /// Right-hand side `b` of `C d + s = b`: the slack of each inequality at `d = 0`.
    pub ineq_rhs: &'a [f64],
    /// Deadline of the whole solve.
    pub deadline: Option<Instant>,
    /// Absolute caps on the termination residuals (the SQP sets them from its own
    /// tolerance, so that the QP is solved at least as accurately as the NLP needs).
    pub abs_tol: Tolerances,
    /// Relative tolerance of residuals and complementarity (`Settings::qp_tol`, or
    /// `Settings::rti_qp_tol` in a real-time iteration).
    pub rel_tol: f64,
    /// A warm start of the multipliers; `None`: the interior or least-squares start.
    pub warm: Option<QpWarmStart<'a>>,
    /// Without a warm start: begin at the interior start of `Settings::qp_start_mu` (the
    /// primal iterate is informative: a given or shifted guess) or, when `false`, at the
    /// least-squares start (the primal iterate is the constant cold start, whose step the
    /// least-squares point finds in one solve).
    pub interior_start: bool,
}

/// Workspace and result of the interior-point method; allocated once.
#[derive(Debug)]
pub struct Ipm {
    /// Solution `[d; y]` in KKT order (`y` = dynamics multipliers).
    pub v: Vec<f64>,
    /// Inequality multipliers `z ≥ 0`.
    pub z: Vec<f64>,
    /// Slacks `s ≥ 0`.
    pub s: Vec<f64>,
    dv: Vec<f64>,
    dz: Vec<f64>,
    ds: Vec<f64>,
    dv_aff: Vec<f64>,
    dz_aff: Vec<f64>,
    ds_aff: Vec<f64>,
    r: Vec<f64>,
    r_i: Vec<f64>,
    r_sz: Vec<f64>,
    rhs: Vec<f64>,
    res: Vec<f64>,
    tmp: Vec<f64>,
    tmp_m: Vec<f64>,
    sigma: Vec<f64>,
    /// `1/s` of the current iterate.
    inv_s: Vec<f64>,
    /// 1 on primal, 0 on dual unknowns (masks without branches).
    primal: Vec<f64>,
    diag: Vec<f64>,
    /// Assembled values of `K` (only for backends that factor assembled values).
    k_values: Vec<f64>,
    /// The stage Hessians of the QP, symmetrised (from their upper triangles).
    h0: Vec<Vec<f64>>,
    /// Condensed stage Hessians `H_s + C_sᵀΣC_s` (`h0` where the stage has no general
    /// inequalities).
    hc: Vec<Vec<f64>>,
    /// The nonzeros `(a, b, h_ab)`, `a ≤ b`, of each `h0` between the stage's own
    /// variables, when few enough for a sparse product (else empty and `h0_dense`).
    h0_nz: Vec<Vec<(usize, usize, f64)>>,
    h0_dense: Vec<bool>,
    /// Scratch of the block products (`2 nz`).
    scratch: Vec<f64>,
    /// Primal shift of the inertia correction of the current QP (it only grows within one).
    pub inertia_shift: f64,
    /// The shift the previous QP needed (the next one starts from a third of it).
    last_shift: f64,
}

impl Ipm {
    /// Allocates the workspace.
    #[must_use]
    pub fn new(layout: &KktLayout, pattern: &KktPattern, m: usize) -> Self {
        let n = layout.n;
        let nz = layout.dims.nz();
        let v = || vec![0.0; n];
        let w = || vec![0.0; m];
        Self {
            v: v(),
            z: w(),
            s: w(),
            dv: v(),
            dz: w(),
            ds: w(),
            dv_aff: v(),
            dz_aff: w(),
            ds_aff: w(),
            r: v(),
            r_i: w(),
            r_sz: w(),
            rhs: v(),
            res: v(),
            tmp: v(),
            tmp_m: w(),
            sigma: w(),
            inv_s: w(),
            primal: layout
                .signs
                .iter()
                .map(|&s| if s > 0 { 1.0 } else { 0.0 })
                .collect(),
            diag: v(),
            k_values: vec![0.0; pattern.nnz()],
            h0: vec![vec![0.0; nz * nz]; layout.zmaps.len()],
            hc: vec![vec![0.0; nz * nz]; layout.zmaps.len()],
            // (Not `vec![…; n]`: its clones would not keep the capacity.)
            h0_nz: (0..layout.zmaps.len())
                .map(|_| Vec::with_capacity(nz * (nz + 1) / 2))
                .collect(),
            h0_dense: vec![true; layout.zmaps.len()],
            scratch: vec![0.0; 2 * nz],
            inertia_shift: 0.0,
            last_shift: 0.0,
        }
    }

    /// Solves the QP. `check_inertia` enables the inertia correction (needed when the
    /// Hessian may be indefinite).
    pub fn solve(
        &mut self,
        qp: &QpData<'_>,
        factor: &mut impl KktFactor,
        settings: &Settings,
        check_inertia: bool,
    ) -> QpStats {
        let mut info = QpStats::default();
        self.last_shift = self.inertia_shift;
        self.inertia_shift = 0.0;

        self.load_hessians(qp);

        if let Some(QpWarmStart { y, z }) = qp.warm {
            for ((v, &yi), &pm) in self.v.iter_mut().zip(y).zip(&self.primal) {
                *v = (1.0 - pm) * yi;
            }
            for ((s, zi), (&b, &zw)) in self
                .s
                .iter_mut()
                .zip(&mut self.z)
                .zip(qp.ineq_rhs.iter().zip(z))
            {
                *s = b.max(WARM_FLOOR);
                *zi = zw.max(WARM_FLOOR);
            }
            if let Some(done) = self.attempt(qp, factor, settings, check_inertia, &mut info) {
                return done;
            }
        }
        let m = qp.ineq.len();
        if let (Some(mu0), true) = (settings.qp_start_mu, m > 0 && qp.interior_start) {
            // The interior start: step zero, slacks the distances to the bounds (at least
            // INTERIOR_FLOOR), multipliers μ0 / s.
            self.v.fill(0.0);
            for ((s, z), &b) in self.s.iter_mut().zip(&mut self.z).zip(qp.ineq_rhs) {
                *s = b.max(INTERIOR_FLOOR);
                *z = mu0 / *s;
            }
            if let Some(done) = self.attempt(qp, factor, settings, check_inertia, &mut info) {
                return done;
            }
        }
        let done = info.iterations;
        if let Err(status) =
            self.least_squares_start(qp, factor, settings, check_inertia, &mut info)
        {
            info.status = status;
            return info;
        }
        let mut cold = self.iterate(qp, factor, settings, check_inertia, info);
        cold.iterations += done;
        cold
    }

    /// The predictor-corrector iterations from the start just set: their result if it
    /// ended solved (or out of time), else `None` with their iterations, times and
    /// regularisations carried in `info`, for the next start to retry.
    fn attempt(
        &mut self,
        qp: &QpData<'_>,
        factor: &mut impl KktFactor,
        settings: &Settings,
        check_inertia: bool,
        info: &mut QpStats,
    ) -> Option<QpStats> {
        let before = info.iterations;
        let mut tried = self.iterate(qp, factor, settings, check_inertia, *info);
        tried.iterations += before;
        if matches!(tried.status, QpStatus::Solved | QpStatus::MaxTime) {
            return Some(tried);
        }
        info.iterations = tried.iterations;
        info.time_factor = tried.time_factor;
        info.time_solve = tried.time_solve;
        info.dynamic_reg_count = tried.dynamic_reg_count;
        None
    }

    /// The least-squares start: `[v; s; z]` from the QP with `Σ = I`, shifted into the
    /// interior.
    fn least_squares_start(
        &mut self,
        qp: &QpData<'_>,
        factor: &mut impl KktFactor,
        settings: &Settings,
        check_inertia: bool,
        info: &mut QpStats,
    ) -> Result<(), QpStatus> {
        let m = qp.ineq.len();
        let n = qp.layout.n;
        self.sigma.fill(1.0);
        self.factorize(qp, factor, settings, check_inertia, info)?;
        let t = Instant::now();
        // rhs = [−q + Cᵀb; −c]
        for i in 0..n {
            self.rhs[i] = -qp.gradient_defects[i];
        }
        mul_ct(qp, qp.ineq_rhs, &mut self.rhs);
        // With inequalities the least-squares point only seeds the interior point (it is
        // shifted into the interior next), so it takes no refinement; an equality-only QP
        // is solved by it and its Newton step, which take two steps.
        let start_steps = if m > 0 {
            settings.refine_max_iter
        } else {
            settings.refine_max_iter.max(2)
        };
        self.solve_refined(qp, factor, settings, start_steps);
        self.v.copy_from_slice(&self.dv);
        info.time_solve += t.elapsed();
        if m > 0 {
            mul_c(qp, &self.v, &mut self.tmp_m);
            for i in 0..m {
                self.s[i] = qp.ineq_rhs[i] - self.tmp_m[i];
                self.z[i] = -self.s[i];
            }
            shift_positive(&mut self.s);
            shift_positive(&mut self.z);
        }
        Ok(())
    }

    /// The predictor-corrector iterations from the current `(v, s, z)`.
    fn iterate(
        &mut self,
        qp: &QpData<'_>,
        factor: &mut impl KktFactor,
        settings: &Settings,
        check_inertia: bool,
        mut info: QpStats,
    ) -> QpStats {
        let m = qp.ineq.len();
        let q_norm = norm_inf_masked(qp.gradient_defects, &qp.layout.signs, 1);
        let c_norm =
            norm_inf_masked(qp.gradient_defects, &qp.layout.signs, -1).max(norm_inf(qp.ineq_rhs));
        let mut last_res_p = f64::INFINITY;
        for iter in 0..settings.qp_max_iter {
            info.iterations = iter + 1;
            let res = self.residuals(qp);
            info.mu = res.mu;
            info.dual_residual = res.res_d;
            info.primal_residual = res.res_p;
            last_res_p = res.res_p;
            if let Some(status) = self.termination(qp, &res, q_norm, c_norm) {
                info.status = status;
                return info;
            }

            // Factorise K with Σ = Z/S.
            self.update_scaling();
            if let Err(status) = self.factorize(qp, factor, settings, check_inertia, &mut info) {
                info.status = status;
                return info;
            }
            let t = Instant::now();
            if m == 0 {
                self.equality_newton_step(qp, factor, settings);
            } else {
                self.predictor_corrector_step(qp, factor, settings, res.mu);
            }
            info.time_solve += t.elapsed();
        }
        info.status = if m > 0 && last_res_p > 1e-6 * (1.0 + c_norm) {
            QpStatus::Infeasible
        } else {
            QpStatus::MaxIterations
        };
        info
    }

    /// The residuals of the current iterate, left in `r` and `r_i`:
    /// `r = K0 v + r0 + [Cᵀz; 0]` (with the inertia shift on the primal block) and
    /// `r_i = C d + s − b`, with `K0 = [H Eᵀ; E 0]` the matrix without `Σ` and
    /// regularisation; their norms and `μ = sᵀz / m`.
    fn residuals(&mut self, qp: &QpData<'_>) -> Residuals {
        let m = qp.ineq.len();
        let hessians = StageHessians {
            dense: &self.h0,
            nonzeros: &self.h0_nz,
            is_dense: &self.h0_dense,
        };
        k0_product(
            qp.layout,
            &hessians,
            qp.evals,
            &self.v,
            &mut self.r,
            &mut self.scratch,
        );
        // The inertia correction is part of the QP's Hessian.
        let shift = self.inertia_shift;
        for (((r, &r0), &v), &pm) in self
            .r
            .iter_mut()
            .zip(qp.gradient_defects)
            .zip(&self.v)
            .zip(&self.primal)
        {
            *r += r0 + shift * pm * v;
        }
        mul_ct(qp, &self.z, &mut self.r);
        let (mut res_d, mut res_eq) = (0.0_f64, 0.0_f64);
        for (&r, &pm) in self.r.iter().zip(&self.primal) {
            res_d = res_d.max(r.abs() * pm);
            res_eq = res_eq.max(r.abs() * (1.0 - pm));
        }
        mul_c(qp, &self.v, &mut self.r_i);
        let (mut sz, mut res_in) = (0.0, 0.0_f64);
        for (((ri, &s), &z), &b) in self
            .r_i
            .iter_mut()
            .zip(&self.s)
            .zip(&self.z)
            .zip(qp.ineq_rhs)
        {
            *ri += s - b;
            sz += s * z;
            res_in = res_in.max(ri.abs());
        }
        let mu = if m > 0 { sz / m as f64 } else { 0.0 };
        Residuals {
            res_d,
            res_p: res_eq.max(res_in),
            mu,
        }
    }

    /// Whether the iterations stop at residuals `res`: [`QpStatus::Solved`] when the dual
    /// and primal residuals are below their (relative, capped, floored) tolerances and
    /// every `s_i z_i` is small; [`QpStatus::Infeasible`] when complementarity has gone
    /// to zero with the constraints still violated or a certificate of primal
    /// infeasibility is found; [`QpStatus::MaxTime`] past the deadline.
    fn termination(
        &mut self,
        qp: &QpData<'_>,
        res: &Residuals,
        q_norm: f64,
        c_norm: f64,
    ) -> Option<QpStatus> {
        let m = qp.ineq.len();
        let tol = qp.rel_tol;
        let Residuals { res_d, res_p, mu } = *res;
        let Tolerances {
            dual: tol_d,
            primal: tol_p,
            complementarity: tol_mu,
        } = qp.abs_tol;
        if res_d
            <= (tol * (1.0 + q_norm))
                .min(tol_d)
                .max(1e-14 * (1.0 + q_norm))
            && res_p
                <= (tol * (1.0 + c_norm))
                    .min(tol_p)
                    .max(1e-14 * (1.0 + c_norm))
            && mu <= tol
            && self.s.iter().zip(&self.z).all(|(s, z)| s * z <= tol_mu)
        {
            return Some(QpStatus::Solved);
        }
        // Complementarity gone to zero while the constraints stay violated: the
        // interior point has converged to a least-violation point, not a solution.
        let stalled_infeasible = mu < 1e-3 * tol && res_p > 1e3 * tol * (1.0 + c_norm);
        if m > 0 && (stalled_infeasible || self.primal_infeasible(qp)) {
            return Some(QpStatus::Infeasible);
        }
        if let Some(d) = qp.deadline
            && Instant::now() >= d
        {
            return Some(QpStatus::MaxTime);
        }
        None
    }

    /// The scaling `Σ = Z/S` (and `S⁻¹`) of the current iterate.
    fn update_scaling(&mut self) {
        for ((sig, inv), (&s, &z)) in self
            .sigma
            .iter_mut()
            .zip(&mut self.inv_s)
            .zip(self.s.iter().zip(&self.z))
        {
            *inv = 1.0 / s;
            *sig = z * *inv;
        }
    }

    /// Equality-constrained QP: one Newton step `v ← v + Δv` solves it.
    fn equality_newton_step(
        &mut self,
        qp: &QpData<'_>,
        factor: &mut impl KktFactor,
        settings: &Settings,
    ) {
        let n = qp.layout.n;
        self.newton_rhs(qp, false);
        self.solve_refined(qp, factor, settings, settings.refine_max_iter.max(2));
        for i in 0..n {
            self.v[i] += self.dv[i];
        }
    }

    /// One Mehrotra step at complementarity `mu`: the predictor (affine scaling,
    /// `r_sz = −s∘z`) gives `α_aff` and `μ_aff`, hence the centring `σ = (μ_aff/μ)³`; the
    /// corrector solves with `r_sz = −s∘z − Δs_aff∘Δz_aff + σμ`; the iterate moves by the
    /// corrector step scaled to the fraction to the boundary `max(τ, 1 − μ)`.
    fn predictor_corrector_step(
        &mut self,
        qp: &QpData<'_>,
        factor: &mut impl KktFactor,
        settings: &Settings,
        mu: f64,
    ) {
        let m = qp.ineq.len();
        let tau = settings.qp_step_fraction;
        // Predictor (affine scaling): r_sz = −s∘z.
        for ((r, &s), &z) in self.r_sz.iter_mut().zip(&self.s).zip(&self.z) {
            *r = -s * z;
        }
        self.newton_rhs(qp, true);
        self.solve_refined(qp, factor, settings, 0);
        self.recover_dz_ds(qp);
        let alpha_aff = self.step_length(1.0);
        let mut mu_aff = 0.0;
        for ((&s, &ds), (&z, &dz)) in self.s.iter().zip(&self.ds).zip(self.z.iter().zip(&self.dz)) {
            mu_aff += (s + alpha_aff * ds) * (z + alpha_aff * dz);
        }
        mu_aff /= m as f64;
        let sigma_c = (mu_aff / mu).clamp(0.0, 1.0).powi(3);
        std::mem::swap(&mut self.dv, &mut self.dv_aff);
        std::mem::swap(&mut self.dz, &mut self.dz_aff);
        std::mem::swap(&mut self.ds, &mut self.ds_aff);
        // Corrector: r_sz = −s∘z − Δs_aff∘Δz_aff + σμ.
        let target = sigma_c * mu;
        for ((r, (&s, &z)), (&ds, &dz)) in self
            .r_sz
            .iter_mut()
            .zip(self.s.iter().zip(&self.z))
            .zip(self.ds_aff.iter().zip(&self.dz_aff))
        {
            *r = -s * z - ds * dz + target;
        }
        self.newton_rhs(qp, true);
        self.solve_refined(qp, factor, settings, settings.refine_max_iter);
        self.recover_dz_ds(qp);
        // Fraction to the boundary τ_k = max(τ, 1 − μ) (IPOPT's rule): near the
        // solution the step goes closer to the boundary, so the residuals fall by more
        // than 1/(1 − τ) per iteration.
        let alpha = self.step_length(tau.max(1.0 - mu));
        for (v, &dv) in self.v.iter_mut().zip(&self.dv) {
            *v += alpha * dv;
        }
        for ((s, z), (&ds, &dz)) in self
            .s
            .iter_mut()
            .zip(&mut self.z)
            .zip(self.ds.iter().zip(&self.dz))
        {
            *s += alpha * ds;
            *z += alpha * dz;
        }
    }

    /// Assembles `K` with the current `Σ` and factorises it. With `check_inertia` (exact
    /// Hessians), pivots are not forced to their expected signs; instead the number of
    /// negative pivots must equal the number of dual unknowns (the QP is then convex on
    /// the null space of its equality constraints), else the primal block is shifted by
    /// an increasing multiple of the identity and the matrix refactorised.
    fn factorize(
        &mut self,
        qp: &QpData<'_>,
        factor: &mut impl KktFactor,
        settings: &Settings,
        check_inertia: bool,
        info: &mut QpStats,
    ) -> Result<(), QpStatus> {
        let t = Instant::now();
        let n_dual = qp.layout.signs.iter().filter(|&&s| s < 0).count();
        loop {
            self.assemble_k(qp, settings);
            let parts = KktParts {
                layout: qp.layout,
                pattern: qp.pattern,
                hc: &self.hc,
                evals: qp.evals,
                diag: &self.diag,
            };
            let result = factor.factor_parts(&parts, &mut self.k_values, !check_inertia);
            match result {
                Ok(fi) => {
                    info.dynamic_reg_count += fi.dynamic_reg_count;
                    // No pivot replaced: every pivot had its expected sign, so the inertia
                    // is (n_primal, n_dual, 0) and the QP is convex on the null space.
                    let inertia_ok = match fi.negative_pivots {
                        Some(neg) => neg == n_dual,
                        None => fi.dynamic_reg_count == 0,
                    };
                    if !check_inertia || inertia_ok {
                        break;
                    }
                }
                Err(FactorError::ZeroPivot { .. }) if check_inertia => {}
                Err(_) => {
                    info.time_factor += t.elapsed();
                    return Err(QpStatus::NumericalFailure);
                }
            }
            // Wrong inertia: shift the primal block and try again.
            self.inertia_shift = if self.inertia_shift == 0.0 {
                settings.inertia_shift_init.max(self.last_shift / 3.0)
            } else {
                self.inertia_shift * 10.0
            };
            if self.inertia_shift > settings.inertia_shift_max {
                info.time_factor += t.elapsed();
                return Err(QpStatus::NumericalFailure);
            }
        }
        info.inertia_shift = self.inertia_shift;
        info.time_factor += t.elapsed();
        Ok(())
    }

    /// Assembles and factorises `K` once with the current interior-point scaling (a
    /// profiling hook: the benchmark times one KKT factorisation with it).
    ///
    /// # Errors
    /// [`FactorError`] from the backend.
    pub fn refactor(
        &mut self,
        qp: &QpData<'_>,
        factor: &mut impl KktFactor,
        settings: &Settings,
    ) -> Result<crate::kkt::FactorInfo, FactorError> {
        self.load_hessians(qp);
        for i in 0..qp.ineq.len() {
            self.sigma[i] = if self.s[i] > 0.0 {
                self.z[i] / self.s[i]
            } else {
                1.0
            };
        }
        self.assemble_k(qp, settings);
        let parts = KktParts {
            layout: qp.layout,
            pattern: qp.pattern,
            hc: &self.hc,
            evals: qp.evals,
            diag: &self.diag,
        };
        factor.factor_parts(&parts, &mut self.k_values, true)
    }

    /// Symmetrised copies of the QP's stage Hessians (`h0`), which the condensed
    /// Hessians start from: stages without general inequalities keep them for the whole
    /// QP, the others are recomputed with each Σ.
    fn load_hessians(&mut self, qp: &QpData<'_>) {
        let nz = qp.layout.dims.nz();
        for (s, e) in qp.evals.iter().enumerate() {
            self.h0[s].copy_from_slice(&e.hess);
            crate::kkt::assembly::symmetrize(&mut self.h0[s], nz);
            self.hc[s].copy_from_slice(&self.h0[s]);
            // The residual's product runs over the nonzeros when they are at most a
            // quarter of the block (Gauss-Newton Hessians of weighted differences are
            // nearly diagonal); entries outside the stage's own variables never count.
            let zmap = &qp.layout.zmaps[s];
            let list = &mut self.h0_nz[s];
            list.clear();
            let h = &self.h0[s];
            for (i, &(a, _)) in zmap.iter().enumerate() {
                for &(b, _) in &zmap[i..] {
                    let v = h[a * nz + b];
                    if v != 0.0 {
                        list.push((a, b, v));
                    }
                }
            }
            self.h0_dense[s] = 4 * list.len() > zmap.len() * zmap.len();
        }
    }

    /// The pieces of `K` with the current `Σ`: condensed Hessians of the stages with
    /// general inequalities, and the diagonal.
    fn assemble_k(&mut self, qp: &QpData<'_>, settings: &Settings) {
        let nz = qp.layout.dims.nz();
        let ineq = qp.ineq;
        let nb = ineq.n_box();
        for (s, e) in qp.evals.iter().enumerate() {
            if ineq.gen_start[s] == ineq.gen_start[s + 1] {
                continue;
            }
            let hc = &mut self.hc[s];
            hc.copy_from_slice(&self.h0[s]);
            for row in ineq.gen_start[s]..ineq.gen_start[s + 1] {
                let sig = self.sigma[nb + row];
                let j = ineq.gen_row[row];
                let g = &e.jac_g[j * nz..(j + 1) * nz];
                for a in 0..nz {
                    if g[a] == 0.0 {
                        continue;
                    }
                    for b in 0..nz {
                        hc[a * nz + b] += sig * g[a] * g[b];
                    }
                }
            }
        }
        let shift = self.inertia_shift;
        for (i, d) in self.diag.iter_mut().enumerate() {
            *d = if qp.layout.signs[i] > 0 {
                settings.static_reg_primal + shift
            } else {
                -settings.static_reg_dual
            };
        }
        for i in 0..nb {
            self.diag[ineq.box_pos[i]] += self.sigma[i];
        }
    }

    /// `rhs = [−r_d − Cᵀ S⁻¹(r_sz + Z r_i); −r_p]` (without inequalities: `−r`).
    fn newton_rhs(&mut self, qp: &QpData<'_>, with_ineq: bool) {
        for (rhs, &r) in self.rhs.iter_mut().zip(&self.r) {
            *rhs = -r;
        }
        if with_ineq {
            for ((t, &rsz), ((&z, &ri), &inv)) in self
                .tmp_m
                .iter_mut()
                .zip(&self.r_sz)
                .zip(self.z.iter().zip(&self.r_i).zip(&self.inv_s))
            {
                *t = -(rsz + z * ri) * inv;
            }
            mul_ct(qp, &self.tmp_m, &mut self.rhs);
        }
    }

    /// Solves `K dv = rhs`, then takes up to `steps` iterative-refinement steps against `K`
    /// without static regularisation. The interior-point iteration recomputes its
    /// residuals exactly every iteration, so directions need only modest accuracy: the
    /// predictor takes none, the corrector `refine_max_iter`.
    fn solve_refined(
        &mut self,
        qp: &QpData<'_>,
        factor: &mut impl KktFactor,
        settings: &Settings,
        steps: usize,
    ) {
        let n = qp.layout.n;
        self.dv.copy_from_slice(&self.rhs);
        factor.solve(&mut self.dv);
        let rhs_norm = norm_inf(&self.rhs).max(1e-300);
        for _ in 0..steps {
            // res = rhs − K dv with K = [Hc Eᵀ; E 0] + diag − (ρ, −δ).
            let hc = &self.hc;
            qp.layout.mul_blocks(
                |s| &hc[s],
                qp.evals,
                &self.dv,
                &mut self.res,
                &mut self.scratch,
            );
            for i in 0..n {
                let reg = if qp.layout.signs[i] > 0 {
                    settings.static_reg_primal
                } else {
                    -settings.static_reg_dual
                };
                self.res[i] = self.rhs[i] - (self.res[i] + (self.diag[i] - reg) * self.dv[i]);
            }
            if norm_inf(&self.res) <= settings.refine_tol * rhs_norm {
                break;
            }
            self.tmp.copy_from_slice(&self.res);
            factor.solve(&mut self.tmp);
            for i in 0..n {
                self.dv[i] += self.tmp[i];
            }
        }
    }

    /// `Δs = −r_i − CΔd`, `Δz = (r_sz − ZΔs)/S`.
    fn recover_dz_ds(&mut self, qp: &QpData<'_>) {
        mul_c(qp, &self.dv, &mut self.ds);
        for ((ds, dz), ((&ri, &rsz), (&z, &inv))) in self.ds.iter_mut().zip(&mut self.dz).zip(
            self.r_i
                .iter()
                .zip(&self.r_sz)
                .zip(self.z.iter().zip(&self.inv_s)),
        ) {
            *ds = -ri - *ds;
            *dz = (rsz - z * *ds) * inv;
        }
    }

    /// Largest `α ≤ 1` with `s + αΔs ≥ (1 − τ)s`, `z + αΔz ≥ (1 − τ)z` (branch-free: the
    /// ratio of a non-negative step is replaced by +∞).
    fn step_length(&self, tau: f64) -> f64 {
        let mut alpha: f64 = 1.0;
        for ((&s, &ds), (&z, &dz)) in self.s.iter().zip(&self.ds).zip(self.z.iter().zip(&self.dz)) {
            let a_s = if ds < 0.0 {
                -tau * s / ds
            } else {
                f64::INFINITY
            };
            let a_z = if dz < 0.0 {
                -tau * z / dz
            } else {
                f64::INFINITY
            };
            alpha = alpha.min(a_s.min(a_z));
        }
        alpha
    }

    /// Farkas certificate `Eᵀy + Cᵀz ≈ 0`, `cᵀy − bᵀz > 0` from the current multipliers.
    fn primal_infeasible(&mut self, qp: &QpData<'_>) -> bool {
        let layout = qp.layout;
        let z_norm = norm_inf(&self.z);
        if z_norm < 1e6 {
            return false;
        }
        self.tmp.fill(0.0);
        mul_et(qp, &self.v, &mut self.tmp);
        mul_ct(qp, &self.z, &mut self.tmp);
        let mut t = -dot(qp.ineq_rhs, &self.z);
        for i in 0..layout.n {
            if layout.signs[i] < 0 {
                t += qp.gradient_defects[i] * self.v[i];
            }
        }
        let dual_res = norm_inf_masked(&self.tmp, &layout.signs, 1);
        t > 0.0 && dual_res <= 1e-6 * t
    }
}

/// `out += Eᵀ y` where `y` sits on the dual positions of `v`.
pub(crate) fn mul_et(qp: &QpData<'_>, v: &[f64], out: &mut [f64]) {
    let l = qp.layout;
    let (nx, nz) = (l.dims.nx, l.dims.nz());
    for k in 0..l.dims.horizon {
        let y = &v[l.pos_lam[k + 1]..l.pos_lam[k + 1] + nx];
        let jac = &qp.evals[k].jac_f;
        for &(a, pa) in &l.zmaps[k] {
            let mut acc = 0.0;
            for j in 0..nx {
                acc += jac[j * nz + a] * y[j];
            }
            out[pa] += acc;
        }
        for j in 0..nx {
            out[l.pos_x[k + 1] + j] -= y[j];
        }
    }
}

/// `out = C v` (length m).
pub(crate) fn mul_c(qp: &QpData<'_>, v: &[f64], out: &mut [f64]) {
    let ineq = qp.ineq;
    let nb = ineq.n_box();
    let nz = qp.layout.dims.nz();
    let (out_box, out_gen) = out.split_at_mut(nb);
    for ((o, &pos), &sign) in out_box.iter_mut().zip(&ineq.box_pos).zip(&ineq.box_sign) {
        *o = sign * v[pos];
    }
    for (o, (&s, &j)) in out_gen
        .iter_mut()
        .zip(ineq.gen_stage.iter().zip(&ineq.gen_row))
    {
        let g = &qp.evals[s].jac_g[j * nz..(j + 1) * nz];
        *o = qp.layout.zmaps[s].iter().map(|&(a, pa)| g[a] * v[pa]).sum();
    }
}

/// `out += Cᵀ z`.
pub(crate) fn mul_ct(qp: &QpData<'_>, z: &[f64], out: &mut [f64]) {
    let ineq = qp.ineq;
    let nb = ineq.n_box();
    let nz = qp.layout.dims.nz();
    let (z_box, z_gen) = z.split_at(nb);
    for ((&zi, &pos), &sign) in z_box.iter().zip(&ineq.box_pos).zip(&ineq.box_sign) {
        out[pos] += sign * zi;
    }
    for (&zr, (&s, &j)) in z_gen.iter().zip(ineq.gen_stage.iter().zip(&ineq.gen_row)) {
        let g = &qp.evals[s].jac_g[j * nz..(j + 1) * nz];
        for &(a, pa) in &qp.layout.zmaps[s] {
            out[pa] += g[a] * zr;
        }
    }
}

pub(crate) fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

pub(crate) fn norm_inf(a: &[f64]) -> f64 {
    a.iter().fold(0.0, |m, x| m.max(x.abs()))
}

pub(crate) fn norm_inf_masked(a: &[f64], signs: &[i8], sign: i8) -> f64 {
    a.iter()
        .zip(signs)
        .filter(|(_, s)| **s == sign)
        .fold(0.0, |m, (x, _)| m.max(x.abs()))
}

/// The warm start's floor on slacks and multipliers (as the least-squares start's).
const WARM_FLOOR: f64 = 1e-2;

/// The interior start's floor on slacks (HPIPM's `thr0`).
const INTERIOR_FLOOR: f64 = 0.1;

/// Shifts `v` so that its smallest entry is at least 1 when any entry is not positive.
fn shift_positive(v: &mut [f64]) {
    let min = v.iter().copied().fold(f64::INFINITY, f64::min);
    if min <= 0.0 {
        for x in v.iter_mut() {
            *x += 1.0 - min;
        }
    } else {
        // Keep the start away from the boundary.
        for x in v.iter_mut() {
            *x = x.max(1e-2);
        }
    }
}

/// The residual norms of one iterate ([`Ipm::residuals`]).
#[derive(Debug, Clone, Copy)]
struct Residuals {
    /// Dual residual: `‖r‖∞` over the primal rows.
    res_d: f64,
    /// Primal residual: the larger of `‖r‖∞` over the dual (equality) rows and `‖r_i‖∞`.
    res_p: f64,
    /// Complementarity `μ = sᵀz / m` (zero without inequalities).
    mu: f64,
}

/// The QP's stage Hessians as the residual product reads them: each dense (symmetrised)
/// and, where few enough, as its nonzeros `(a, b, h_ab)`, `a ≤ b` ([`Ipm::load_hessians`]).
struct StageHessians<'a> {
    dense: &'a [Vec<f64>],
    nonzeros: &'a [Vec<(usize, usize, f64)>],
    is_dense: &'a [bool],
}

impl StageHessians<'_> {
    /// `hz[a] = (H_s vz)[a]` for every `(a, _)` of `zmap` (`vz` zero outside it).
    #[inline(always)]
    fn product(&self, s: usize, zmap: &[(usize, usize)], vz: &[f64], hz: &mut [f64]) {
        let nz = vz.len();
        if self.is_dense[s] {
            for &(a, _) in zmap {
                hz[a] = crate::kkt::dense::dot(&self.dense[s][a * nz..(a + 1) * nz], vz);
            }
        } else {
            hz.fill(0.0);
            for &(a, b, h) in &self.nonzeros[s] {
                hz[a] += h * vz[b];
                if a != b {
                    hz[b] += h * vz[a];
                }
            }
        }
    }
}

/// `out = K0 v` with `K0 = [H Eᵀ; E 0]` (the QP's matrix without `Σ` and regularisation).
#[allow(unsafe_code)]
fn k0_product(
    layout: &KktLayout,
    hessians: &StageHessians<'_>,
    evals: &[StageEval],
    v: &[f64],
    out: &mut [f64],
    scratch: &mut [f64],
) {
    #[cfg(target_arch = "x86_64")]
    if crate::kkt::isa::avx2_fma() {
        // SAFETY: `avx2_fma()` detected AVX2 and FMA on this CPU.
        unsafe { k0_product_v3(layout, hessians, evals, v, out, scratch) };
        return;
    }
    k0_product_body(layout, hessians, evals, v, out, scratch);
}

/// [`k0_product_body`] compiled for AVX2 + FMA (the same operations four lanes wide, so
/// the same result to the last bit: no multiply-add is fused).
#[cfg(target_arch = "x86_64")]
#[inline(never)]
#[target_feature(enable = "avx2,fma")]
fn k0_product_v3(
    layout: &KktLayout,
    hessians: &StageHessians<'_>,
    evals: &[StageEval],
    v: &[f64],
    out: &mut [f64],
    scratch: &mut [f64],
) {
    k0_product_body(layout, hessians, evals, v, out, scratch);
}

#[inline(always)]
fn k0_product_body(
    layout: &KktLayout,
    hessians: &StageHessians<'_>,
    evals: &[StageEval],
    v: &[f64],
    out: &mut [f64],
    scratch: &mut [f64],
) {
    layout.mul_blocks_with(
        |s, zmap, vz, hz| hessians.product(s, zmap, vz, hz),
        evals,
        v,
        out,
        scratch,
    );
}
