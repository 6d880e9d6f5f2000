//! Finite-difference checks of derivatives: the one checker of the workspace.
//!
//! Central differences `(φ(z + h e_i) − φ(z − h e_i)) / 2h` with `h = ε^{1/3} max(1, |z_i|)`
//! have truncation error `O(h²)` and rounding error `O(ε/h)`, about 1e-10 relative for
//! smooth functions of moderate scale.

use crate::error::EvalError;
use crate::functions::{HessianRequest, OcpFunctions, Stage, StageEval};
use crate::settings::HessianMode;

/// Largest absolute discrepancies between analytic and finite-difference derivatives.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct FdReport {
    /// Dynamics Jacobian.
    pub jac_f: f64,
    /// Cost gradient.
    pub grad: f64,
    /// Constraint Jacobian.
    pub jac_g: f64,
    /// Exact Lagrangian Hessian (against differences of the Lagrangian gradient).
    pub hess: f64,
}

impl FdReport {
    /// The largest of the four.
    #[must_use]
    pub fn max(&self) -> f64 {
        self.jac_f.max(self.grad).max(self.jac_g).max(self.hess)
    }
}

fn step(z: f64) -> f64 {
    f64::EPSILON.cbrt() * z.abs().max(1.0)
}

/// Central-difference gradient of a scalar function.
pub fn gradient(mut f: impl FnMut(&[f64]) -> f64, z: &[f64]) -> Vec<f64> {
    let mut zp = z.to_vec();
    (0..z.len())
        .map(|i| {
            let h = step(z[i]);
            zp[i] = z[i] + h;
            let fp = f(&zp);
            zp[i] = z[i] - h;
            let fm = f(&zp);
            zp[i] = z[i];
            (fp - fm) / (2.0 * h)
        })
        .collect()
}

/// Central-difference Jacobian (row-major, `m × n`) of a vector function with `m` outputs.
pub fn jacobian(mut f: impl FnMut(&[f64], &mut [f64]), z: &[f64], m: usize) -> Vec<f64> {
    let n = z.len();
    let mut jac = vec![0.0; m * n];
    let mut zp = z.to_vec();
    let mut fp = vec![0.0; m];
    let mut fm = vec![0.0; m];
    for i in 0..n {
        let h = step(z[i]);
        zp[i] = z[i] + h;
        f(&zp, &mut fp);
        zp[i] = z[i] - h;
        f(&zp, &mut fm);
        zp[i] = z[i];
        for j in 0..m {
            jac[j * n + i] = (fp[j] - fm[j]) / (2.0 * h);
        }
    }
    jac
}

fn max_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).fold(0.0, |m, (x, y)| m.max((x - y).abs()))
}

/// Checks the derivatives of `stage` at `z` with multipliers `lambda`, `nu` against
/// central differences of [`OcpFunctions::values`] (first derivatives) and of the
/// Lagrangian gradient `∇J + J_fᵀλ + J_gᵀν` (exact Hessian).
///
/// # Errors
/// Any evaluation error of the functions.
pub fn check_stage(
    funcs: &mut impl OcpFunctions,
    stage: Stage,
    z: &[f64],
    param: &[f64],
    lambda: &[f64],
    nu: &[f64],
) -> Result<FdReport, EvalError> {
    let dims = funcs.dims();
    let nz = dims.nz();
    let mut eval = StageEval::for_stage(&dims, stage);
    let req = HessianRequest {
        mode: HessianMode::Exact,
        lambda,
        nu,
    };
    funcs.derivatives(stage, z, param, req, &mut eval)?;
    let nf = eval.f.len();
    let ng = eval.g.len();
    let mut scratch = StageEval::for_stage(&dims, stage);
    let mut err = None;

    let mut values = |zz: &[f64], out: &mut [f64]| {
        if let Err(e) = funcs.values(stage, zz, param, &mut scratch) {
            err = Some(e);
        }
        out[..nf].copy_from_slice(&scratch.f);
        out[nf] = scratch.cost;
        out[nf + 1..].copy_from_slice(&scratch.g);
    };
    let jac = jacobian(&mut values, z, nf + 1 + ng);
    if let Some(e) = err.take() {
        return Err(e);
    }
    let mut report = FdReport {
        jac_f: max_diff(&eval.jac_f, &jac[..nf * nz]),
        grad: max_diff(&eval.grad, &jac[nf * nz..(nf + 1) * nz]),
        jac_g: max_diff(&eval.jac_g, &jac[(nf + 1) * nz..]),
        hess: 0.0,
    };

    // Hessian: differences of the Lagrangian gradient.
    let mut d = StageEval::for_stage(&dims, stage);
    let mut grad_l = |zz: &[f64], out: &mut [f64]| {
        if let Err(e) = funcs.derivatives(stage, zz, param, req, &mut d) {
            err = Some(e);
        }
        for a in 0..nz {
            let mut v = d.grad[a];
            for (j, l) in lambda.iter().enumerate().take(nf) {
                v += d.jac_f[j * nz + a] * l;
            }
            for (j, n) in nu.iter().enumerate().take(ng) {
                v += d.jac_g[j * nz + a] * n;
            }
            out[a] = v;
        }
    };
    let hess_fd = jacobian(&mut grad_l, z, nz);
    if let Some(e) = err {
        return Err(e);
    }
    report.hess = max_diff(&eval.hess, &hess_fd);
    Ok(report)
}
