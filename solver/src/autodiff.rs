//! Exact derivatives of an [`OcpModel`] by forward-mode dual numbers of static width `NZ`.
//!
//! Jacobians come from one evaluation with `DualSVec64<NZ>` (first derivatives in every
//! direction of `z = (x, u, p)` at once); second derivatives from `Dual2SVec64<NZ>`. Static
//! widths keep every evaluation free of heap allocation.

use num_dual::{Dual2SVec64, DualSVec64};

use crate::error::{EvalError, ProblemError};
use crate::functions::{HessianRequest, OcpFunctions, Stage, StageEval};
use crate::problem::{OcpDims, OcpModel};
use crate::settings::HessianMode;

type D1<const NZ: usize> = DualSVec64<NZ>;
type D2<const NZ: usize> = Dual2SVec64<NZ>;

/// [`OcpFunctions`] for any [`OcpModel`] by automatic differentiation; `NZ` must equal
/// `nx + nu + np`.
///
/// ```
/// use dmpc_solver::{AutoDiff, OcpDims, OcpModel, Scalar};
/// struct Integrator;
/// impl OcpModel for Integrator {
///     fn dims(&self) -> OcpDims { OcpDims { horizon: 5, nx: 1, nu: 1, nr: 2, ..Default::default() } }
///     fn dynamics<T: Scalar>(&self, _k: usize, x: &[T], u: &[T], _p: &[T], _th: &[f64], xn: &mut [T]) {
///         xn[0] = x[0] + u[0] * 0.1;
///     }
///     fn stage_residual<T: Scalar>(&self, _k: usize, x: &[T], u: &[T], _p: &[T], _th: &[f64], r: &mut [T]) {
///         r[0] = x[0];
///         r[1] = u[0];
///     }
/// }
/// let ad = AutoDiff::<_, 2>::new(Integrator).unwrap();
/// assert!(AutoDiff::<_, 3>::new(Integrator).is_err());
/// # let _ = ad;
/// ```
#[derive(Debug)]
pub struct AutoDiff<M, const NZ: usize> {
    model: M,
    dims: OcpDims,
    buf1: Vec<D1<NZ>>,
    buf2: Vec<D2<NZ>>,
    buf0: Vec<f64>,
}

impl<M: OcpModel, const NZ: usize> AutoDiff<M, NZ> {
    /// Wraps `model`.
    ///
    /// # Errors
    /// [`ProblemError::AdWidth`] when `NZ != nx + nu + np`.
    pub fn new(model: M) -> Result<Self, ProblemError> {
        let dims = model.dims();
        if dims.nz() != NZ {
            return Err(ProblemError::AdWidth {
                nz: NZ,
                expected: dims.nz(),
            });
        }
        let width = [
            dims.nx,
            dims.nr,
            dims.nr_terminal,
            dims.nr_global,
            dims.ng,
            dims.ng_terminal,
            1,
        ]
        .into_iter()
        .max()
        .unwrap_or(1);
        Ok(Self {
            model,
            dims,
            buf1: vec![D1::<NZ>::from_re(0.0); width],
            buf2: vec![D2::<NZ>::from_re(0.0); width],
            buf0: vec![0.0; width],
        })
    }

    /// The general (non-least-squares) cost term of `stage` alone.
    fn general_cost<T: crate::Scalar>(&self, stage: Stage, z: &[T], param: &[f64]) -> T {
        let d = self.dims;
        let (x, rest) = z.split_at(d.nx);
        let (u, p) = rest.split_at(d.nu);
        match stage {
            Stage::Path(k) => self.model.stage_cost(k, x, u, p, param),
            Stage::Terminal => self.model.terminal_cost(x, p, param),
            Stage::Global => self.model.global_cost(p, param),
        }
    }

    /// The wrapped model.
    pub fn model(&self) -> &M {
        &self.model
    }

    /// The wrapped model, mutably (e.g. to change a weight between solves).
    pub fn model_mut(&mut self) -> &mut M {
        &mut self.model
    }
}

/// `true` when every entry is finite: `x − x` is `0` for a finite `x` and NaN otherwise,
/// so the sum over four independent lanes is NaN exactly when some entry is not finite
/// (branch-free, and vectorised, unlike `all(is_finite)`).
#[expect(clippy::eq_op, reason = "x − x is the finiteness test")]
fn finite(v: &[f64]) -> bool {
    let mut acc = [0.0_f64; 4];
    let chunks = v.chunks_exact(4);
    let rest = chunks.remainder();
    for c in chunks {
        for r in 0..4 {
            acc[r] += c[r] - c[r];
        }
    }
    let mut s = (acc[0] + acc[1]) + (acc[2] + acc[3]);
    for x in rest {
        s += x - x;
    }
    !s.is_nan()
}

/// Evaluates the pieces of `stage` with scalar type `T` on `z`, calling `sink` for each
/// output group: (0) dynamics (unless `with_dynamics` is false), (1) residuals (unless
/// `with_residuals` is false), (2) inequalities, and returns the general cost. The slices given to `sink` live in `buf`.
macro_rules! eval_stage {
    ($self:ident, $stage:expr, $z:expr, $param:expr, $buf:expr, $sink:expr) => {
        eval_stage!($self, $stage, $z, $param, $buf, $sink, true, true)
    };
    ($self:ident, $stage:expr, $z:expr, $param:expr, $buf:expr, $sink:expr, $with_dynamics:expr) => {
        eval_stage!($self, $stage, $z, $param, $buf, $sink, $with_dynamics, true)
    };
    ($self:ident, $stage:expr, $z:expr, $param:expr, $buf:expr, $sink:expr, $with_dynamics:expr, $with_residuals:expr) => {{
        let d = $self.dims;
        let (x, rest) = $z.split_at(d.nx);
        let (u, p) = rest.split_at(d.nu);
        let m = &$self.model;
        match $stage {
            Stage::Path(k) => {
                if $with_dynamics {
                    m.dynamics(k, x, u, p, $param, &mut $buf[..d.nx]);
                    $sink(0, &$buf[..d.nx]);
                }
                if $with_residuals {
                    m.stage_residual(k, x, u, p, $param, &mut $buf[..d.nr]);
                    $sink(1, &$buf[..d.nr]);
                }
                m.path_constraints(k, x, u, p, $param, &mut $buf[..d.ng]);
                $sink(2, &$buf[..d.ng]);
                m.stage_cost(k, x, u, p, $param)
            }
            Stage::Terminal => {
                if $with_residuals {
                    m.terminal_residual(x, p, $param, &mut $buf[..d.nr_terminal]);
                    $sink(1, &$buf[..d.nr_terminal]);
                }
                m.terminal_constraints(x, p, $param, &mut $buf[..d.ng_terminal]);
                $sink(2, &$buf[..d.ng_terminal]);
                m.terminal_cost(x, p, $param)
            }
            Stage::Global => {
                if $with_residuals {
                    m.global_residual(p, $param, &mut $buf[..d.nr_global]);
                    $sink(1, &$buf[..d.nr_global]);
                }
                m.global_cost(p, $param)
            }
        }
    }};
}

impl<M: OcpModel, const NZ: usize> OcpFunctions for AutoDiff<M, NZ> {
    fn dims(&self) -> OcpDims {
        self.dims
    }

    fn values(
        &mut self,
        stage: Stage,
        z: &[f64],
        param: &[f64],
        out: &mut StageEval,
    ) -> Result<(), EvalError> {
        let err = |what| EvalError {
            stage: stage.index(self.dims.horizon),
            what,
        };
        let mut buf = std::mem::take(&mut self.buf0);
        let mut cost = 0.0;
        let l = eval_stage!(
            self,
            stage,
            z,
            param,
            buf,
            |group: usize, v: &[f64]| match group {
                0 => out.f.copy_from_slice(v),
                1 => cost += 0.5 * v.iter().map(|r| r * r).sum::<f64>(),
                _ => out.g.copy_from_slice(v),
            }
        );
        self.buf0 = buf;
        out.cost = cost + l;
        if !finite(&out.f) {
            return Err(err("dynamics value"));
        }
        if !out.cost.is_finite() {
            return Err(err("cost value"));
        }
        if !finite(&out.g) {
            return Err(err("constraint value"));
        }
        Ok(())
    }

    fn derivatives(
        &mut self,
        stage: Stage,
        z: &[f64],
        param: &[f64],
        hessian: HessianRequest<'_>,
        out: &mut StageEval,
    ) -> Result<(), EvalError> {
        out.grad.fill(0.0);
        out.hess.fill(0.0);
        out.jac_f.fill(0.0);
        out.jac_g.fill(0.0);

        // The dynamics by hand where the model has them.
        let by_hand = self.dynamics_jacobian_by_hand(stage, z, param, out);
        // First derivatives of dynamics, residuals and constraints in one pass.
        let z1 = seed1::<NZ>(z);
        // J_rᵀJ_r from the first-order pass: the Gauss-Newton Hessian, and in exact mode the
        // residuals' whole Hessian when the model declares them affine.
        let affine = self.model.residuals_affine();
        // (A hybrid request is the Gauss-Newton Hessian: the SQP resolves it per iteration.)
        let jtj = matches!(hessian.mode, HessianMode::GaussNewton | HessianMode::Hybrid) || affine;
        let mut cost = self.first_order_pass(stage, &z1, param, jtj, by_hand, out);

        // Second derivatives: the general cost always; in exact mode the rest of the
        // Lagrangian (the residuals only when they are not declared affine).
        cost += self.second_order_pass(stage, z, &z1, param, hessian, by_hand, !affine, out);
        out.cost = cost;
        check_derivatives(stage.index(self.dims.horizon), out)
    }
}

/// `z` seeded for first derivatives: entry `i` is `z_i + ε_i`, one direction per variable.
/// (Inlined, as are [`seed2`] and [`add_second_order`]: the duals are about 1 kB each and a
/// call would copy them; callgrind counted 7 % more instructions in a linearisation.)
#[inline(always)]
fn seed1<const NZ: usize>(z: &[f64]) -> [D1<NZ>; NZ] {
    let mut z1 = [D1::<NZ>::from_re(0.0); NZ];
    for (i, zi) in z1.iter_mut().enumerate() {
        *zi = D1::<NZ>::from_re(z[i]).derivative(i);
    }
    z1
}

/// `z` seeded for second derivatives: entry `i` is `z_i + ε_i` with a second-order part.
#[inline(always)]
fn seed2<const NZ: usize>(z: &[f64]) -> [D2<NZ>; NZ] {
    let mut z2 = [D2::<NZ>::from_re(0.0); NZ];
    for (i, zi) in z2.iter_mut().enumerate() {
        *zi = D2::<NZ>::from_re(z[i]).derivative(i);
    }
    z2
}

/// Adds the second-order pass to `out`: `∇l` (the general cost's gradient) to the
/// gradient, and `∇²(lag + l)` (the Lagrangian's Hessian) to the Hessian.
#[inline(always)]
fn add_second_order<const NZ: usize>(l: &D2<NZ>, lag: &D2<NZ>, out: &mut StageEval) {
    let nz = NZ;
    if let Some(v1) = l.v1.0.as_ref() {
        for a in 0..nz {
            out.grad[a] += v1[a];
        }
    }
    // ∇²(lag + l) entry by entry, as the duals' sum would form it (a structurally zero
    // part, `None`, adds nothing), without building the sum.
    let (hl, hlag) = (l.v2.0.as_ref(), lag.v2.0.as_ref());
    for a in 0..nz {
        for b in 0..nz {
            let h = match (hlag, hl) {
                (Some(x), Some(y)) => x[(a, b)] + y[(a, b)],
                (Some(x), None) => x[(a, b)],
                (None, Some(y)) => y[(a, b)],
                (None, None) => return,
            };
            out.hess[a * nz + b] += h;
        }
    }
}

/// Every value and derivative of `out` finite, or the [`EvalError`] naming the first
/// group (dynamics, cost, constraints) that is not, at stage index `stage`.
fn check_derivatives(stage: usize, out: &StageEval) -> Result<(), EvalError> {
    let err = |what| EvalError { stage, what };
    if !finite(&out.f) || !finite(&out.jac_f) {
        return Err(err("dynamics value or Jacobian"));
    }
    if !out.cost.is_finite() || !finite(&out.grad) || !finite(&out.hess) {
        return Err(err("cost value, gradient or Hessian"));
    }
    if !finite(&out.g) || !finite(&out.jac_g) {
        return Err(err("constraint value or Jacobian"));
    }
    Ok(())
}

impl<M: OcpModel, const NZ: usize> AutoDiff<M, NZ> {
    /// The dynamics value `f` and Jacobian `∂f/∂z` by hand
    /// ([`OcpModel::dynamics_jacobian`]) into `out`, for a path stage whose model has them;
    /// `false` (and nothing written) otherwise.
    fn dynamics_jacobian_by_hand(
        &self,
        stage: Stage,
        z: &[f64],
        param: &[f64],
        out: &mut StageEval,
    ) -> bool {
        match stage {
            Stage::Path(k) => {
                let d = self.dims;
                let (x, rest) = z.split_at(d.nx);
                let (u, p) = rest.split_at(d.nu);
                self.model
                    .dynamics_jacobian(k, x, u, p, param, &mut out.f, &mut out.jac_f)
            }
            _ => false,
        }
    }

    /// The first-order pass on `z1` (seeded by [`seed1`]): the dynamics `f, ∂f/∂z`
    /// (unless `by_hand`), the constraints `g, ∂g/∂z`, and from the residuals `r` the
    /// gradient `J_rᵀ r` and, when `gn` (Gauss-Newton, or affine residuals), the Hessian `J_rᵀ J_r`, all into
    /// `out`. Returns the least-squares cost `½‖r‖²`.
    fn first_order_pass(
        &mut self,
        stage: Stage,
        z1: &[D1<NZ>; NZ],
        param: &[f64],
        gn: bool,
        by_hand: bool,
        out: &mut StageEval,
    ) -> f64 {
        let nz = NZ;
        let mut cost = 0.0;
        let mut buf = std::mem::take(&mut self.buf1);
        let (f, jac_f, g, jac_g, grad, hess) = (
            &mut out.f,
            &mut out.jac_f,
            &mut out.g,
            &mut out.jac_g,
            &mut out.grad,
            &mut out.hess,
        );
        let _ = eval_stage!(
            self,
            stage,
            z1,
            param,
            buf,
            |group: usize, v: &[D1<NZ>]| {
                for (j, vj) in v.iter().enumerate() {
                    let row = vj.eps.0.as_ref();
                    match group {
                        0 => {
                            f[j] = vj.re;
                            if let Some(e) = row {
                                jac_f[j * nz..(j + 1) * nz].copy_from_slice(e.as_slice());
                            }
                        }
                        1 => {
                            cost += 0.5 * vj.re * vj.re;
                            if let Some(e) = row {
                                // Residual rows are sparse (a weighted difference touches one
                                // or two variables): skip the zero entries of J_r.
                                for a in 0..nz {
                                    let ea = e[a];
                                    if ea == 0.0 {
                                        continue;
                                    }
                                    grad[a] += vj.re * ea;
                                    if gn {
                                        let h = &mut hess[a * nz..(a + 1) * nz];
                                        for (hb, eb) in h.iter_mut().zip(e.iter()) {
                                            *hb += ea * eb;
                                        }
                                    }
                                }
                            }
                        }
                        _ => {
                            g[j] = vj.re;
                            if let Some(e) = row {
                                jac_g[j * nz..(j + 1) * nz].copy_from_slice(e.as_slice());
                            }
                        }
                    }
                }
            },
            !by_hand
        );
        self.buf1 = buf;
        cost
    }

    /// The second-order pass: `l`, the general cost with its first and second derivatives,
    /// and `lag`, zero in Gauss-Newton mode and otherwise the rest of the Lagrangian
    /// `λᵀf + ½‖r‖² + νᵀg` (without `½‖r‖²` unless `with_residuals`) (the dynamics term by hand into `out.hess` where the model has
    /// [`OcpModel::dynamics_hessian`] and `by_hand`, the Jacobian by hand too), added to
    /// `out` by [`add_second_order`]. Returns the value of `l`.
    #[allow(clippy::too_many_arguments)]
    fn second_order_pass(
        &mut self,
        stage: Stage,
        z: &[f64],
        z1: &[D1<NZ>; NZ],
        param: &[f64],
        hessian: HessianRequest<'_>,
        by_hand: bool,
        with_residuals: bool,
        out: &mut StageEval,
    ) -> f64 {
        let mut buf = std::mem::take(&mut self.buf2);
        let mut lag = D2::<NZ>::from_re(0.0);
        let (lambda, nu) = (hessian.lambda, hessian.nu);
        let exact = hessian.mode == HessianMode::Exact;
        // λᵀ∇²f by hand where the model has it (with its Jacobian by hand: the value and
        // first derivatives then need no dual pass over the dynamics either).
        let hessian_by_hand = exact
            && by_hand
            && match stage {
                Stage::Path(k) => {
                    let d = self.dims;
                    let (x, rest) = z.split_at(d.nx);
                    let (u, p) = rest.split_at(d.nu);
                    self.model
                        .dynamics_hessian(k, x, u, p, param, lambda, &mut out.hess)
                }
                _ => false,
            };
        // What is left of the Lagrangian for second-order duals: dynamics not by hand,
        // residuals not declared affine, inequalities.
        let d = self.dims;
        let (has_dynamics, ng) = match stage {
            Stage::Path(_) => (true, d.ng),
            Stage::Terminal => (false, d.ng_terminal),
            Stage::Global => (false, 0),
        };
        let lagrangian_pass =
            exact && ((has_dynamics && !hessian_by_hand) || with_residuals || ng > 0);
        let l = if !lagrangian_pass {
            // Only the general cost: one that touches no variable (the default zero) has a
            // structurally zero derivative part, so it skips the second-order pass.
            if self.general_cost(stage, z1, param).eps.0.is_none() {
                D2::<NZ>::from_re(self.general_cost(stage, z, param))
            } else {
                self.general_cost(stage, &seed2::<NZ>(z), param)
            }
        } else {
            let z2 = seed2::<NZ>(z);
            eval_stage!(
                self,
                stage,
                z2,
                param,
                buf,
                |group: usize, v: &[D2<NZ>]| {
                    for (j, vj) in v.iter().enumerate() {
                        match group {
                            0 => lag += *vj * lambda.get(j).copied().unwrap_or(0.0),
                            1 => lag += *vj * *vj * 0.5,
                            _ => lag += *vj * nu.get(j).copied().unwrap_or(0.0),
                        }
                    }
                },
                !hessian_by_hand,
                with_residuals
            )
        };
        self.buf2 = buf;
        let l_re = l.re;
        add_second_order(&l, &lag, out);
        l_re
    }
}

#[cfg(test)]
mod tests {
    use super::{AutoDiff, finite};
    use crate::functions::{HessianRequest, OcpFunctions, Stage, StageEval};
    use crate::problem::{OcpDims, OcpModel, Scalar};
    use crate::settings::HessianMode;

    /// A curved pendulum-like step with affine residuals, declared affine or not.
    struct Model {
        declared: bool,
    }

    impl OcpModel for Model {
        fn dims(&self) -> OcpDims {
            OcpDims {
                horizon: 3,
                nx: 2,
                nu: 1,
                np: 1,
                nr: 3,
                nr_terminal: 2,
                nr_global: 1,
                ..Default::default()
            }
        }
        fn dynamics<T: Scalar>(
            &self,
            _k: usize,
            x: &[T],
            u: &[T],
            p: &[T],
            _t: &[f64],
            xn: &mut [T],
        ) {
            xn[0] = x[0] + x[1] * 0.1;
            xn[1] = x[1] + (x[0].sin() * p[0] + u[0] * x[0].cos()) * 0.1;
        }
        fn stage_residual<T: Scalar>(
            &self,
            _k: usize,
            x: &[T],
            u: &[T],
            p: &[T],
            _t: &[f64],
            r: &mut [T],
        ) {
            r[0] = (x[0] - p[0]) * 2.0;
            r[1] = x[1] * 0.5 - 1.0;
            r[2] = u[0] * 0.1 + x[1];
        }
        fn terminal_residual<T: Scalar>(&self, x: &[T], p: &[T], _t: &[f64], r: &mut [T]) {
            r[0] = x[0] * 3.0 + p[0];
            r[1] = x[1];
        }
        fn global_residual<T: Scalar>(&self, p: &[T], _t: &[f64], r: &mut [T]) {
            r[0] = p[0] - 0.3;
        }
        fn global_cost<T: Scalar>(&self, p: &[T], _t: &[f64]) -> T {
            p[0].exp()
        }
        fn residuals_affine(&self) -> bool {
            self.declared
        }
    }

    /// Declaring affine residuals changes how the exact Hessian is computed (from the
    /// first-order pass), not what it is.
    #[test]
    fn declared_affine_residuals_give_the_same_exact_hessian() {
        let mut declared = AutoDiff::<_, 4>::new(Model { declared: true }).unwrap();
        let mut undeclared = AutoDiff::<_, 4>::new(Model { declared: false }).unwrap();
        let z = [0.4, -0.7, 1.3, 0.2];
        let lambda = [0.9, -1.4];
        let dims = declared.dims();
        for stage in [Stage::Path(1), Stage::Terminal, Stage::Global] {
            let (mut a, mut b) = (
                StageEval::for_stage(&dims, stage),
                StageEval::for_stage(&dims, stage),
            );
            let req = HessianRequest {
                mode: HessianMode::Exact,
                lambda: &lambda,
                nu: &[],
            };
            declared.derivatives(stage, &z, &[], req, &mut a).unwrap();
            undeclared.derivatives(stage, &z, &[], req, &mut b).unwrap();
            assert!(a.hess.iter().any(|&h| h != 0.0), "{stage:?}");
            for (i, (x, y)) in a.hess.iter().zip(&b.hess).enumerate() {
                assert!(
                    (x - y).abs() <= 1e-14 * (1.0 + y.abs()),
                    "{stage:?} [{i}]: {x} vs {y}"
                );
            }
            assert_eq!(a.grad, b.grad);
            assert_eq!(a.cost.to_bits(), b.cost.to_bits());
        }
    }

    #[test]
    fn finite_detects_every_non_finite_entry() {
        let base = [1.0, -2.5, 1e308, -1e308, 5e-324, 0.0, 3.0];
        assert!(finite(&base));
        assert!(finite(&[]));
        for bad in [f64::INFINITY, f64::NEG_INFINITY, f64::NAN] {
            for i in 0..base.len() {
                let mut v = base;
                v[i] = bad;
                assert!(!finite(&v), "{bad} at {i}");
            }
        }
    }
}
