//! Dense Cholesky factor with the O(n²) operations the GP needs: triangular solves,
//! appending a row (new observation) and deleting the first row/column (oldest
//! observation) by a rank-one update. The O(n³) factorisation itself is faer's.

use faer::{Mat, Side};

use crate::error::{GpError, Result};

/// A squared Cholesky pivot below `MIN_PIVOT` times its diagonal entry of `K` counts
/// as a failed factorisation (so jitter is added): such a pivot is a rounding-level
/// remainder, e.g. of a repeated input with negligible noise.
pub(crate) const MIN_PIVOT: f64 = 1e-13;

/// Lower-triangular factor `L` with `K = L Lᵀ`, stored column-major with a fixed
/// leading dimension `cap ≥ n`, so rows can be appended without moving memory.
#[derive(Clone, Debug)]
pub(crate) struct Cholesky {
    n: usize,
    cap: usize,
    /// `l[i + j·cap] = L_ij` for `i ≥ j`.
    l: Vec<f64>,
    /// Scratch for the rank-one update.
    work: Vec<f64>,
}

/// Settings of the jitter escalation: when `K` is not numerically positive definite,
/// `jitter · mean(diag K)` is added to the diagonal, starting at `initial` and growing
/// by `factor` up to `max`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JitterSettings {
    /// First relative jitter tried after the plain factorisation fails.
    pub initial: f64,
    /// Growth factor between attempts (> 1).
    pub factor: f64,
    /// Largest relative jitter tried.
    pub max: f64,
}

impl Default for JitterSettings {
    fn default() -> Self {
        Self {
            initial: 1e-10,
            factor: 10.0,
            max: 1e-4,
        }
    }
}

impl JitterSettings {
    /// Checks `0 < initial ≤ max` and `factor > 1`.
    ///
    /// # Errors
    /// [`GpError::Invalid`] naming the field.
    pub fn validate(&self) -> Result<()> {
        let bad = |field: &str, reason: &str| {
            Err(GpError::Invalid {
                field: format!("jitter.{field}"),
                reason: reason.into(),
            })
        };
        if !(self.initial.is_finite() && self.initial > 0.0) {
            return bad("initial", "must be a positive number");
        }
        if !(self.max.is_finite() && self.max >= self.initial) {
            return bad("max", "must be finite and at least `initial`");
        }
        if !(self.factor.is_finite() && self.factor > 1.0) {
            return bad("factor", "must be greater than 1");
        }
        Ok(())
    }
}

impl Cholesky {
    /// Factorises the symmetric matrix `k` (lower triangle read), adding the smallest
    /// escalating jitter that makes it positive definite. Returns the factor, faer's
    /// factorisation (for the inverse) and the absolute jitter added (0 if none).
    pub(crate) fn factor(
        k: &mut Mat<f64>,
        jitter: &JitterSettings,
        cap: usize,
    ) -> Result<(Self, faer::linalg::solvers::Llt<f64>, f64)> {
        let n = k.nrows();
        let mean_diag = (0..n).map(|i| k[(i, i)]).sum::<f64>() / n.max(1) as f64;
        let mut added = 0.0;
        let mut rel = 0.0;
        loop {
            if let Ok(llt) = k.llt(Side::Lower) {
                let chol = Self::from_faer(&llt, cap);
                if chol.pivots_ok(|i| k[(i, i)]) {
                    return Ok((chol, llt, added));
                }
            }
            rel = if rel == 0.0 {
                jitter.initial
            } else {
                rel * jitter.factor
            };
            if rel > jitter.max * (1.0 + 1e-12) {
                return Err(GpError::NotPositiveDefinite {
                    n,
                    jitter: jitter.max * mean_diag,
                });
            }
            let target = rel * mean_diag.abs().max(f64::MIN_POSITIVE);
            for i in 0..n {
                k[(i, i)] += target - added;
            }
            added = target;
        }
    }

    fn from_faer(llt: &faer::linalg::solvers::Llt<f64>, cap: usize) -> Self {
        let lf = llt.L();
        let n = lf.nrows();
        let cap = cap.max(n);
        let mut l = vec![0.0; cap * cap];
        for j in 0..n {
            for i in j..n {
                l[i + j * cap] = lf[(i, j)];
            }
        }
        Self {
            n,
            cap,
            l,
            work: vec![0.0; cap],
        }
    }

    /// Every squared pivot `L_ii²` is finite and above `MIN_PIVOT · K_ii`.
    fn pivots_ok(&self, diag: impl Fn(usize) -> f64) -> bool {
        (0..self.n).all(|i| {
            let d = self.l[i + i * self.cap];
            d.is_finite() && d * d > MIN_PIVOT * diag(i)
        })
    }

    /// Matrix size.
    pub(crate) fn n(&self) -> usize {
        self.n
    }

    /// `Σ log L_ii = ½ log det K`.
    pub(crate) fn half_log_det(&self) -> f64 {
        (0..self.n).map(|i| self.l[i + i * self.cap].ln()).sum()
    }

    /// Solves `L x = b` in place (`b.len() == n`).
    #[inline]
    pub(crate) fn solve_lower(&self, b: &mut [f64]) {
        let n = self.n;
        for j in 0..n {
            let col = &self.l[j * self.cap..j * self.cap + n];
            let xj = b[j] / col[j];
            b[j] = xj;
            for (bi, &lij) in b[j + 1..n].iter_mut().zip(&col[j + 1..n]) {
                *bi -= xj * lij;
            }
        }
    }

    /// Solves `L X = B` in place for `r` right-hand sides stored one after the other
    /// (`b.len() == r·n`, each block contiguous).
    #[inline]
    pub(crate) fn solve_lower_multi(&self, b: &mut [f64], r: usize) {
        let n = self.n;
        for j in 0..n {
            let col = &self.l[j * self.cap..j * self.cap + n];
            let inv = 1.0 / col[j];
            for s in 0..r {
                let blk = &mut b[s * n..(s + 1) * n];
                let xj = blk[j] * inv;
                blk[j] = xj;
                for (bi, &lij) in blk[j + 1..n].iter_mut().zip(&col[j + 1..n]) {
                    *bi -= xj * lij;
                }
            }
        }
    }

    /// Solves `Lᵀ x = b` in place.
    #[inline]
    pub(crate) fn solve_upper(&self, b: &mut [f64]) {
        let n = self.n;
        for i in (0..n).rev() {
            let col = &self.l[i * self.cap..i * self.cap + n];
            let s: f64 = col[i + 1..n]
                .iter()
                .zip(&b[i + 1..n])
                .map(|(l, x)| l * x)
                .sum();
            b[i] = (b[i] - s) / col[i];
        }
    }

    /// Appends a row and column: `cross[i] = K_{n,i}` for the existing `i < n` and
    /// `diag = K_{n,n}`. O(n²); grows the storage only if `n == cap`.
    ///
    /// `cross` is overwritten with `L⁻¹ cross`.
    pub(crate) fn append(&mut self, cross: &mut [f64], diag: f64) -> Result<()> {
        let n = self.n;
        self.solve_lower(&mut cross[..n]);
        let d2 = diag - cross[..n].iter().map(|x| x * x).sum::<f64>();
        if !(d2.is_finite() && d2 > MIN_PIVOT * diag) {
            return Err(GpError::NotPositiveDefinite {
                n: n + 1,
                jitter: 0.0,
            });
        }
        if n == self.cap {
            self.grow((2 * self.cap).max(4));
        }
        let cap = self.cap;
        for (j, &x) in cross[..n].iter().enumerate() {
            self.l[n + j * cap] = x;
        }
        self.l[n + n * cap] = d2.sqrt();
        self.n = n + 1;
        Ok(())
    }

    /// Makes room for `cap` rows without further allocation.
    pub(crate) fn reserve(&mut self, cap: usize) {
        if cap > self.cap {
            self.grow(cap);
        }
    }

    fn grow(&mut self, new_cap: usize) {
        let mut l = vec![0.0; new_cap * new_cap];
        for j in 0..self.n {
            l[j * new_cap..j * new_cap + self.n]
                .copy_from_slice(&self.l[j * self.cap..j * self.cap + self.n]);
        }
        self.l = l;
        self.cap = new_cap;
        self.work.resize(new_cap, 0.0);
    }

    /// Removes the first row and column of `K` and refactors in O(n²): with
    /// `K = [k₁₁ k₁ᵀ; k₁ K₂₂]` and `L = [l₁₁ 0; l₁ L₂₂]`, `K₂₂ = L₂₂ L₂₂ᵀ + l₁ l₁ᵀ`,
    /// so the new factor is the rank-one update of `L₂₂` by `l₁`.
    pub(crate) fn remove_first(&mut self) {
        let n = self.n;
        if n == 0 {
            return;
        }
        let cap = self.cap;
        let m = n - 1;
        // x = l₁ (column 0 below the diagonal), then shift L₂₂ up and left.
        self.work[..m].copy_from_slice(&self.l[1..n]);
        for j in 0..m {
            let src = (j + 1) * cap + (j + 1);
            let dst = j * cap + j;
            self.l.copy_within(src..src + (m - j), dst);
        }
        self.n = m;
        // Rank-one update L Lᵀ + x xᵀ by Givens-like rotations, column by column.
        let x = &mut self.work[..m];
        for k in 0..m {
            let col = &mut self.l[k * cap..k * cap + m];
            let lkk = col[k];
            let xk = x[k];
            let r = lkk.hypot(xk);
            let inv_lkk = 1.0 / lkk;
            let c = r * inv_lkk;
            let s = xk * inv_lkk;
            let inv_c = lkk / r;
            col[k] = r;
            for (lik, xi) in col[k + 1..m].iter_mut().zip(x[k + 1..m].iter_mut()) {
                let l_new = (*lik + s * *xi) * inv_c;
                *xi = c * *xi - s * l_new;
                *lik = l_new;
            }
        }
    }

    /// `L_ij` (tests only).
    #[cfg(test)]
    pub(crate) fn get(&self, i: usize, j: usize) -> f64 {
        if i >= j {
            self.l[i + j * self.cap]
        } else {
            0.0
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spd(n: usize, shift: usize) -> Mat<f64> {
        // K_ij = exp(−(i−j)²/20) + 0.1 δ_ij over the points i + shift.
        Mat::from_fn(n, n, |i, j| {
            let d = (i + shift) as f64 - (j + shift) as f64;
            (-d * d / 20.0).exp() + if i == j { 0.1 } else { 0.0 }
        })
    }

    #[test]
    fn remove_and_append_match_fresh_factor() {
        let n = 12;
        let mut k = spd(n, 0);
        let (mut c, _, jit) = Cholesky::factor(&mut k, &JitterSettings::default(), n).unwrap();
        assert!(jit.abs() < 1e-300);
        c.remove_first();
        // append point n (index n in the original numbering)
        let mut cross: Vec<f64> = (1..n)
            .map(|i| {
                let d = i as f64 - n as f64;
                (-d * d / 20.0).exp()
            })
            .collect();
        c.append(&mut cross, 1.1).unwrap();
        let mut fresh_k = spd(n, 1);
        let (fresh, _, _) = Cholesky::factor(&mut fresh_k, &JitterSettings::default(), n).unwrap();
        for i in 0..n {
            for j in 0..=i {
                assert!((c.get(i, j) - fresh.get(i, j)).abs() < 1e-12, "{i} {j}");
            }
        }
    }

    #[test]
    fn jitter_escalation_rescues_singular_matrix() {
        let mut k = Mat::from_fn(3, 3, |_, _| 1.0);
        let (c, _, jit) = Cholesky::factor(&mut k, &JitterSettings::default(), 3).unwrap();
        assert!(jit > 0.0 && jit <= 1e-4);
        assert_eq!(c.n(), 3);
    }
}
