//! A compact bounded quasi-Newton minimiser: projected L-BFGS with a projected
//! backtracking (Armijo) line search.
//!
//! Minimises `f(x)` over the box `l ≤ x ≤ u`. Each iteration
//! 1. finds the active set `A = {i : x_i = l_i, g_i > 0} ∪ {i : x_i = u_i, g_i < 0}`,
//! 2. takes the L-BFGS direction `d = −H g` (two-loop recursion) on the free
//!    variables, `d_i = 0` on `A` (falling back to `−g` if `d` is not a descent
//!    direction),
//! 3. backtracks along the projected path `x(t) = P(x + t d)` until
//!    `f(x(t)) ≤ f(x) + c₁ gᵀ(x(t) − x)`,
//! 4. stores the pair `(s, y)` if `sᵀy > ε |s| |y|`.
//!
//! It stops when the projected gradient `|P(x − g) − x|_∞ ≤ gtol`, when the relative
//! decrease `(f_k − f_{k+1}) / max(|f_k|, |f_{k+1}|, 1) ≤ ftol`, or after `max_iter`
//! iterations.

use crate::error::{GpError, Result};

/// Settings of [`BoundedLbfgs`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BoundedLbfgs {
    /// Number of stored correction pairs.
    pub memory: usize,
    /// Maximum number of iterations.
    pub max_iter: usize,
    /// Tolerance on the infinity norm of the projected gradient.
    pub gtol: f64,
    /// Tolerance on the relative decrease of `f`.
    pub ftol: f64,
    /// Armijo constant `c₁ ∈ (0, 1)`.
    pub armijo: f64,
    /// Backtracking factor in `(0, 1)`.
    pub backtrack: f64,
    /// Maximum number of backtracking steps per iteration.
    pub max_backtracks: usize,
}

impl Default for BoundedLbfgs {
    fn default() -> Self {
        Self {
            memory: 10,
            max_iter: 200,
            gtol: 1e-7,
            ftol: 1e-13,
            armijo: 1e-4,
            backtrack: 0.5,
            max_backtracks: 40,
        }
    }
}

/// Why the optimiser stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum OptimStatus {
    /// Projected gradient below `gtol`.
    GradientTolerance,
    /// Relative decrease below `ftol`.
    FunctionTolerance,
    /// No step along the projected path decreased `f` enough.
    LineSearchFailed,
    /// `max_iter` reached.
    MaxIterations,
}

/// Outcome of a minimisation.
#[derive(Clone, Debug, PartialEq)]
pub struct OptimReport {
    /// The best point found.
    pub x: Vec<f64>,
    /// `f(x)`.
    pub f: f64,
    /// Iterations taken.
    pub iterations: usize,
    /// Function (and gradient) evaluations.
    pub evaluations: usize,
    /// Infinity norm of the projected gradient at `x`.
    pub projected_gradient: f64,
    /// Why it stopped.
    pub status: OptimStatus,
}

impl BoundedLbfgs {
    /// Checks the settings' ranges.
    ///
    /// ```
    /// assert!(dmpc_gp::BoundedLbfgs::default().validate().is_ok());
    /// ```
    ///
    /// # Errors
    /// [`GpError::Invalid`] naming the field.
    pub fn validate(&self) -> Result<()> {
        let bad = |field: &str, reason: &str| {
            Err(GpError::Invalid {
                field: format!("optimizer.{field}"),
                reason: reason.into(),
            })
        };
        if self.memory == 0 {
            return bad("memory", "must be at least 1");
        }
        if !(self.gtol >= 0.0 && self.gtol.is_finite()) {
            return bad("gtol", "must be a finite non-negative number");
        }
        if !(self.ftol >= 0.0 && self.ftol.is_finite()) {
            return bad("ftol", "must be a finite non-negative number");
        }
        if !(self.armijo > 0.0 && self.armijo < 1.0) {
            return bad("armijo", "must be in (0, 1)");
        }
        if !(self.backtrack > 0.0 && self.backtrack < 1.0) {
            return bad("backtrack", "must be in (0, 1)");
        }
        Ok(())
    }

    /// Minimises `f` over `[lower, upper]` from `x0` (projected into the box).
    /// `f(x, grad)` returns the value and writes the gradient; a non-finite value
    /// marks a point as infeasible (the line search backs off).
    ///
    /// ```
    /// // min (x−3)² + (y+1)² over [0, 2] × [−5, 5]  →  (2, −1)
    /// let mut f = |x: &[f64], g: &mut [f64]| {
    ///     g[0] = 2.0 * (x[0] - 3.0);
    ///     g[1] = 2.0 * (x[1] + 1.0);
    ///     (x[0] - 3.0).powi(2) + (x[1] + 1.0).powi(2)
    /// };
    /// let r = dmpc_gp::BoundedLbfgs::default()
    ///     .minimize(&mut f, &[0.5, 0.5], &[0.0, -5.0], &[2.0, 5.0]).unwrap();
    /// assert!((r.x[0] - 2.0).abs() < 1e-9 && (r.x[1] + 1.0).abs() < 1e-6);
    /// ```
    ///
    /// # Errors
    /// [`GpError::Dimension`] if the lengths differ, [`GpError::Invalid`] for bad
    /// settings or `lower > upper`, [`GpError::FitFailed`] if `f(x0)` is not finite.
    pub fn minimize<F>(
        &self,
        f: &mut F,
        x0: &[f64],
        lower: &[f64],
        upper: &[f64],
    ) -> Result<OptimReport>
    where
        F: FnMut(&[f64], &mut [f64]) -> f64,
    {
        self.validate()?;
        let n = x0.len();
        for (field, len) in [("lower", lower.len()), ("upper", upper.len())] {
            if len != n {
                return Err(GpError::Dimension {
                    field: field.into(),
                    expected: n,
                    got: len,
                });
            }
        }
        for i in 0..n {
            if lower[i].partial_cmp(&upper[i]).is_none_or(|o| o.is_gt()) {
                return Err(GpError::Invalid {
                    field: format!("lower[{i}]"),
                    reason: format!("lower bound {} above upper bound {}", lower[i], upper[i]),
                });
            }
        }
        let project = |x: &mut [f64]| {
            for i in 0..n {
                x[i] = x[i].clamp(lower[i], upper[i]);
            }
        };
        let mut x = x0.to_vec();
        project(&mut x);
        let mut g = vec![0.0; n];
        let mut fx = f(&x, &mut g);
        let mut evals = 1;
        if !fx.is_finite() || g.iter().any(|v| !v.is_finite()) {
            return Err(GpError::FitFailed(
                "objective not finite at the starting point".into(),
            ));
        }
        let m = self.memory;
        let mut s_hist: Vec<Vec<f64>> = Vec::with_capacity(m);
        let mut y_hist: Vec<Vec<f64>> = Vec::with_capacity(m);
        let mut rho: Vec<f64> = Vec::with_capacity(m);
        let mut d = vec![0.0; n];
        let mut xt = vec![0.0; n];
        let mut gt = vec![0.0; n];
        let mut alpha_buf = vec![0.0; m];
        let mut free = vec![true; n];
        let pg_norm = |x: &[f64], g: &[f64]| {
            (0..n)
                .map(|i| ((x[i] - g[i]).clamp(lower[i], upper[i]) - x[i]).abs())
                .fold(0.0, f64::max)
        };
        let mut status = OptimStatus::MaxIterations;
        let mut stalled = false;
        let mut iterations = 0;
        for it in 0..self.max_iter {
            iterations = it;
            if pg_norm(&x, &g) <= self.gtol {
                status = OptimStatus::GradientTolerance;
                break;
            }
            for i in 0..n {
                let at_lower = x[i] <= lower[i] && g[i] > 0.0;
                let at_upper = x[i] >= upper[i] && g[i] < 0.0;
                free[i] = !(at_lower || at_upper) && lower[i] < upper[i];
            }
            // Two-loop recursion on the free variables.
            for i in 0..n {
                d[i] = if free[i] { -g[i] } else { 0.0 };
            }
            let k = s_hist.len();
            for j in (0..k).rev() {
                let a = rho[j] * masked_dot(&s_hist[j], &d, &free);
                alpha_buf[j] = a;
                for i in 0..n {
                    if free[i] {
                        d[i] -= a * y_hist[j][i];
                    }
                }
            }
            if k > 0 {
                let sy = masked_dot(&s_hist[k - 1], &y_hist[k - 1], &free);
                let yy = masked_dot(&y_hist[k - 1], &y_hist[k - 1], &free);
                if sy > 0.0 && yy > 0.0 {
                    let gamma = sy / yy;
                    for v in &mut d {
                        *v *= gamma;
                    }
                }
            }
            for j in 0..k {
                let b = rho[j] * masked_dot(&y_hist[j], &d, &free);
                for i in 0..n {
                    if free[i] {
                        d[i] += (alpha_buf[j] - b) * s_hist[j][i];
                    }
                }
            }
            let slope: f64 = d.iter().zip(&g).map(|(a, b)| a * b).sum();
            if slope.is_nan() || slope >= 0.0 {
                s_hist.clear();
                y_hist.clear();
                rho.clear();
                for i in 0..n {
                    d[i] = if free[i] { -g[i] } else { 0.0 };
                }
            }
            // First step of a fresh memory: at most unit length in the max norm.
            let mut t = if s_hist.is_empty() {
                let dmax = d.iter().fold(0.0_f64, |a, v| a.max(v.abs()));
                if dmax > 1.0 { 1.0 / dmax } else { 1.0 }
            } else {
                1.0
            };
            let mut accepted = false;
            let mut ft = f64::INFINITY;
            for _ in 0..self.max_backtracks {
                for i in 0..n {
                    xt[i] = x[i] + t * d[i];
                }
                project(&mut xt);
                let decrease: f64 = (0..n).map(|i| g[i] * (xt[i] - x[i])).sum();
                ft = f(&xt, &mut gt);
                evals += 1;
                if ft.is_finite()
                    && gt.iter().all(|v| v.is_finite())
                    && ft <= fx + self.armijo * decrease
                    && decrease < 0.0
                {
                    accepted = true;
                    break;
                }
                t *= self.backtrack;
            }
            if !accepted {
                if !s_hist.is_empty() {
                    // Retry once from steepest descent with a fresh memory.
                    s_hist.clear();
                    y_hist.clear();
                    rho.clear();
                    continue;
                }
                status = OptimStatus::LineSearchFailed;
                break;
            }
            let mut s = vec![0.0; n];
            let mut y = vec![0.0; n];
            for i in 0..n {
                s[i] = xt[i] - x[i];
                y[i] = gt[i] - g[i];
            }
            let sy: f64 = s.iter().zip(&y).map(|(a, b)| a * b).sum();
            let sn = s.iter().map(|v| v * v).sum::<f64>().sqrt();
            let yn = y.iter().map(|v| v * v).sum::<f64>().sqrt();
            if sy > 1e-10 * sn * yn {
                if s_hist.len() == m {
                    s_hist.remove(0);
                    y_hist.remove(0);
                    rho.remove(0);
                }
                s_hist.push(s);
                y_hist.push(y);
                rho.push(1.0 / sy);
            }
            let rel = (fx - ft) / fx.abs().max(ft.abs()).max(1.0);
            x.copy_from_slice(&xt);
            g.copy_from_slice(&gt);
            fx = ft;
            iterations = it + 1;
            if rel <= self.ftol {
                // A stalled quasi-Newton model is reset once before giving up: stale
                // curvature pairs can produce tiny steps far from a stationary point.
                if stalled || s_hist.len() <= 1 {
                    status = OptimStatus::FunctionTolerance;
                    break;
                }
                stalled = true;
                s_hist.clear();
                y_hist.clear();
                rho.clear();
            } else {
                stalled = false;
            }
        }
        let projected_gradient = pg_norm(&x, &g);
        if projected_gradient <= self.gtol {
            status = OptimStatus::GradientTolerance;
        }
        Ok(OptimReport {
            x,
            f: fx,
            iterations,
            evaluations: evals,
            projected_gradient,
            status,
        })
    }
}

fn masked_dot(a: &[f64], b: &[f64], free: &[bool]) -> f64 {
    a.iter()
        .zip(b)
        .zip(free)
        .filter(|(_, f)| **f)
        .map(|((x, y), _)| x * y)
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rosenbrock_unconstrained_and_bounded() {
        let mut f = |x: &[f64], g: &mut [f64]| {
            let (a, b) = (x[0], x[1]);
            g[0] = -2.0 * (1.0 - a) - 400.0 * a * (b - a * a);
            g[1] = 200.0 * (b - a * a);
            (1.0 - a).powi(2) + 100.0 * (b - a * a).powi(2)
        };
        let opt = BoundedLbfgs {
            max_iter: 500,
            ..BoundedLbfgs::default()
        };
        let r = opt
            .minimize(&mut f, &[-1.2, 1.0], &[-5.0, -5.0], &[5.0, 5.0])
            .unwrap();
        assert!(
            (r.x[0] - 1.0).abs() < 1e-6 && (r.x[1] - 1.0).abs() < 1e-6,
            "{r:?}"
        );
        // With b ≤ 0.5 the optimum is on the bound: b = 0.5, a ≈ 0.7085.
        let r = opt
            .minimize(&mut f, &[-1.2, 0.4], &[-5.0, -5.0], &[5.0, 0.5])
            .unwrap();
        assert!((r.x[1] - 0.5).abs() < 1e-12, "{r:?}");
        assert!(r.projected_gradient < 1e-6, "{r:?}");
    }

    #[test]
    fn bad_bounds_are_errors() {
        let mut f = |_: &[f64], _: &mut [f64]| 0.0;
        assert!(
            BoundedLbfgs::default()
                .minimize(&mut f, &[0.0], &[1.0], &[0.0])
                .is_err()
        );
    }
}
