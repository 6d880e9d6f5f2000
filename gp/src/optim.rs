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
        let bounds = BoxBounds::new(x0.len(), lower, upper)?;
        let n = x0.len();
        let mut x = x0.to_vec();
        bounds.project(&mut x);
        let mut g = vec![0.0; n];
        let fx = f(&x, &mut g);
        let mut evals = 1;
        if !fx.is_finite() || g.iter().any(|v| !v.is_finite()) {
            return Err(GpError::FitFailed(
                "objective not finite at the starting point".into(),
            ));
        }
        let mut cur = Point { x, g, f: fx };
        let mut memory = Memory::new(self.memory);
        let mut d = vec![0.0; n];
        let mut trial = Point {
            x: vec![0.0; n],
            g: vec![0.0; n],
            f: f64::INFINITY,
        };
        let mut free = vec![true; n];
        let mut status = OptimStatus::MaxIterations;
        let mut stalled = false;
        let mut iterations = 0;
        for it in 0..self.max_iter {
            iterations = it;
            if bounds.pg_norm(&cur.x, &cur.g) <= self.gtol {
                status = OptimStatus::GradientTolerance;
                break;
            }
            bounds.free_set(&cur.x, &cur.g, &mut free);
            memory.direction(&cur.g, &free, &mut d);
            let slope: f64 = d.iter().zip(&cur.g).map(|(a, b)| a * b).sum();
            if slope.is_nan() || slope >= 0.0 {
                memory.clear();
                steepest_descent(&cur.g, &free, &mut d);
            }
            // First step of a fresh memory: at most unit length in the max norm.
            let t = if memory.is_empty() {
                let dmax = d.iter().fold(0.0_f64, |a, v| a.max(v.abs()));
                if dmax > 1.0 { 1.0 / dmax } else { 1.0 }
            } else {
                1.0
            };
            let (accepted, tried) = self.line_search(f, &bounds, &cur, &d, t, &mut trial);
            evals += tried;
            if !accepted {
                if !memory.is_empty() {
                    // Retry once from steepest descent with a fresh memory.
                    memory.clear();
                    continue;
                }
                status = OptimStatus::LineSearchFailed;
                break;
            }
            memory.update(&cur, &trial);
            let (fx, ft) = (cur.f, trial.f);
            let rel = (fx - ft) / fx.abs().max(ft.abs()).max(1.0);
            cur.x.copy_from_slice(&trial.x);
            cur.g.copy_from_slice(&trial.g);
            cur.f = ft;
            iterations = it + 1;
            if rel <= self.ftol {
                // A stalled quasi-Newton model is reset once before giving up: stale
                // curvature pairs can produce tiny steps far from a stationary point.
                if stalled || memory.len() <= 1 {
                    status = OptimStatus::FunctionTolerance;
                    break;
                }
                stalled = true;
                memory.clear();
            } else {
                stalled = false;
            }
        }
        let projected_gradient = bounds.pg_norm(&cur.x, &cur.g);
        if projected_gradient <= self.gtol {
            status = OptimStatus::GradientTolerance;
        }
        Ok(OptimReport {
            x: cur.x,
            f: cur.f,
            iterations,
            evaluations: evals,
            projected_gradient,
            status,
        })
    }

    /// Step 3, the projected backtracking line search from `cur` along `d` with first
    /// step `t`: `x(t) = P(x + t d)` is accepted when `f(x(t))` and its gradient are
    /// finite and `f(x(t)) ≤ f(x) + c₁ gᵀ(x(t) − x)` with `gᵀ(x(t) − x) < 0`, else
    /// `t ← backtrack · t`, at most `max_backtracks` times. The last point tried is left
    /// in `trial`. Returns whether it was accepted and the number of evaluations.
    fn line_search<F>(
        &self,
        f: &mut F,
        bounds: &BoxBounds<'_>,
        cur: &Point,
        d: &[f64],
        mut t: f64,
        trial: &mut Point,
    ) -> (bool, usize)
    where
        F: FnMut(&[f64], &mut [f64]) -> f64,
    {
        let n = d.len();
        let (x, g) = (&cur.x, &cur.g);
        let mut evals = 0;
        for _ in 0..self.max_backtracks {
            for i in 0..n {
                trial.x[i] = x[i] + t * d[i];
            }
            bounds.project(&mut trial.x);
            let decrease: f64 = (0..n).map(|i| g[i] * (trial.x[i] - x[i])).sum();
            trial.f = f(&trial.x, &mut trial.g);
            evals += 1;
            if trial.f.is_finite()
                && trial.g.iter().all(|v| v.is_finite())
                && trial.f <= cur.f + self.armijo * decrease
                && decrease < 0.0
            {
                return (true, evals);
            }
            t *= self.backtrack;
        }
        (false, evals)
    }
}

/// A point of the minimisation with its value `f(x)` and gradient `g = ∇f(x)`.
#[derive(Debug)]
struct Point {
    x: Vec<f64>,
    g: Vec<f64>,
    f: f64,
}

/// The box `l ≤ x ≤ u`.
#[derive(Debug, Clone, Copy)]
struct BoxBounds<'a> {
    lower: &'a [f64],
    upper: &'a [f64],
}

impl<'a> BoxBounds<'a> {
    /// The box `[lower, upper]` of `n` variables.
    ///
    /// # Errors
    /// [`GpError::Dimension`] if a length differs from `n`, [`GpError::Invalid`] if some
    /// `lower_i > upper_i` (or either is NaN).
    fn new(n: usize, lower: &'a [f64], upper: &'a [f64]) -> Result<Self> {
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
        Ok(Self { lower, upper })
    }

    /// The projection `x ← P(x) = clamp(x, l, u)`.
    fn project(&self, x: &mut [f64]) {
        for i in 0..self.lower.len() {
            x[i] = x[i].clamp(self.lower[i], self.upper[i]);
        }
    }

    /// The projected-gradient norm `|P(x − g) − x|_∞`.
    fn pg_norm(&self, x: &[f64], g: &[f64]) -> f64 {
        (0..self.lower.len())
            .map(|i| ((x[i] - g[i]).clamp(self.lower[i], self.upper[i]) - x[i]).abs())
            .fold(0.0, f64::max)
    }

    /// Step 1: `free_i` is false on the active set
    /// `A = {i : x_i = l_i, g_i > 0} ∪ {i : x_i = u_i, g_i < 0}` and on fixed variables
    /// (`l_i = u_i`).
    fn free_set(&self, x: &[f64], g: &[f64], free: &mut [bool]) {
        let (lower, upper) = (self.lower, self.upper);
        for i in 0..lower.len() {
            let at_lower = x[i] <= lower[i] && g[i] > 0.0;
            let at_upper = x[i] >= upper[i] && g[i] < 0.0;
            free[i] = !(at_lower || at_upper) && lower[i] < upper[i];
        }
    }
}

/// The steepest-descent direction on the free variables: `d_i = −g_i` if free, else 0.
fn steepest_descent(g: &[f64], free: &[bool], d: &mut [f64]) {
    for i in 0..d.len() {
        d[i] = if free[i] { -g[i] } else { 0.0 };
    }
}

/// The L-BFGS memory: the last `m` correction pairs `(s_j, y_j)` with `ρ_j = 1/(s_jᵀy_j)`,
/// oldest first.
#[derive(Debug)]
struct Memory {
    m: usize,
    s_hist: Vec<Vec<f64>>,
    y_hist: Vec<Vec<f64>>,
    rho: Vec<f64>,
    alpha_buf: Vec<f64>,
}

impl Memory {
    /// An empty memory of `m` pairs.
    fn new(m: usize) -> Self {
        Self {
            m,
            s_hist: Vec::with_capacity(m),
            y_hist: Vec::with_capacity(m),
            rho: Vec::with_capacity(m),
            alpha_buf: vec![0.0; m],
        }
    }

    /// Number of stored pairs.
    fn len(&self) -> usize {
        self.s_hist.len()
    }

    /// Whether no pair is stored.
    fn is_empty(&self) -> bool {
        self.s_hist.is_empty()
    }

    /// Forgets every pair.
    fn clear(&mut self) {
        self.s_hist.clear();
        self.y_hist.clear();
        self.rho.clear();
    }

    /// Step 2, the L-BFGS direction `d = −H g` on the free variables by the two-loop
    /// recursion (products restricted to the free variables, the initial `H₀ = γI` with
    /// `γ = sᵀy / yᵀy` of the newest pair), `d_i = 0` on the others.
    fn direction(&mut self, g: &[f64], free: &[bool], d: &mut [f64]) {
        let n = d.len();
        let (s_hist, y_hist, rho) = (&self.s_hist, &self.y_hist, &self.rho);
        steepest_descent(g, free, d);
        let k = s_hist.len();
        for j in (0..k).rev() {
            let a = rho[j] * masked_dot(&s_hist[j], d, free);
            self.alpha_buf[j] = a;
            for i in 0..n {
                if free[i] {
                    d[i] -= a * y_hist[j][i];
                }
            }
        }
        if k > 0 {
            let sy = masked_dot(&s_hist[k - 1], &y_hist[k - 1], free);
            let yy = masked_dot(&y_hist[k - 1], &y_hist[k - 1], free);
            if sy > 0.0 && yy > 0.0 {
                let gamma = sy / yy;
                for v in d.iter_mut() {
                    *v *= gamma;
                }
            }
        }
        for j in 0..k {
            let b = rho[j] * masked_dot(&y_hist[j], d, free);
            for i in 0..n {
                if free[i] {
                    d[i] += (self.alpha_buf[j] - b) * s_hist[j][i];
                }
            }
        }
    }

    /// Step 4: stores `s = x_t − x`, `y = g_t − g` (dropping the oldest pair when full)
    /// if `sᵀy > ε |s| |y|`, `ε = 10⁻¹⁰`.
    fn update(&mut self, cur: &Point, trial: &Point) {
        let n = cur.x.len();
        let mut s = vec![0.0; n];
        let mut y = vec![0.0; n];
        for i in 0..n {
            s[i] = trial.x[i] - cur.x[i];
            y[i] = trial.g[i] - cur.g[i];
        }
        let sy: f64 = s.iter().zip(&y).map(|(a, b)| a * b).sum();
        let sn = s.iter().map(|v| v * v).sum::<f64>().sqrt();
        let yn = y.iter().map(|v| v * v).sum::<f64>().sqrt();
        if sy > 1e-10 * sn * yn {
            if self.s_hist.len() == self.m {
                self.s_hist.remove(0);
                self.y_hist.remove(0);
                self.rho.remove(0);
            }
            self.s_hist.push(s);
            self.y_hist.push(y);
            self.rho.push(1.0 / sy);
        }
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
