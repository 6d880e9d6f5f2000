//! A structure-exploiting LDLᵀ for the stage-interleaved KKT matrix: a dense band of
//! half-width `b` (the stage coupling, `b = 2 nx + nu − 1` in the interleaved order)
//! bordered by `np` dense trailing rows (the global variables, an "arrow").
//!
//! Right-looking elimination of column `j` with pivot `d_j` and multipliers
//! `l_i = a_ij / d_j` updates `a_ik ← a_ik − l_i d_j l_k` only inside the band and the
//! border, so the cost is `O(n b² + n b np)` with contiguous, vectorisable inner loops,
//! against a general sparse factorisation's symbolic indirection. Pivots are regularised
//! exactly like faer's (`±δ` for wrong-sign or tiny pivots with sign hints, only exact zeros
//! without), and `D` is at hand for the inertia.

use super::assembly::KktPattern;
use super::traits::{FactorError, FactorInfo, KktFactor, regularise_pivot};

/// Banded-plus-border LDLᵀ.
#[derive(Debug, Clone)]
pub struct BandedLdlt {
    n: usize,
    n_band: usize,
    bw: usize,
    /// Column-major band: column `j` holds rows `j..=j+bw` at `band[j*(bw+1) + (i-j)]`.
    band: Vec<f64>,
    /// Border rows `n_band..n`, dense over all columns: `border[r*n + j]`.
    border: Vec<f64>,
    d: Vec<f64>,
    l_col: Vec<f64>,
    l_border: Vec<f64>,
    nz_idx: Vec<usize>,
    col_ptr: Vec<usize>,
    row_idx: Vec<usize>,
    signs: Vec<i8>,
    delta: f64,
    eps: f64,
}

impl BandedLdlt {
    /// Lays out the band for `pattern`, whose last `n_border` rows may be dense.
    #[must_use]
    pub fn new(pattern: &KktPattern, signs: &[i8], n_border: usize, delta: f64, eps: f64) -> Self {
        let n = pattern.n;
        let n_band = n - n_border.min(n);
        let mut bw = 0;
        for c in 0..n {
            for &r in &pattern.row_idx[pattern.col_ptr[c]..pattern.col_ptr[c + 1]] {
                if r < n_band {
                    bw = bw.max(r - c);
                }
            }
        }
        Self {
            n,
            n_band,
            bw,
            band: vec![0.0; n_band * (bw + 1)],
            border: vec![0.0; (n - n_band) * n],
            d: vec![0.0; n],
            l_col: vec![0.0; bw + 1],
            l_border: vec![0.0; n - n_band],
            nz_idx: vec![0; bw + 1],
            col_ptr: pattern.col_ptr.clone(),
            row_idx: pattern.row_idx.clone(),
            signs: signs.to_vec(),
            delta,
            eps,
        }
    }

    /// Half-bandwidth of the band part.
    #[must_use]
    pub fn bandwidth(&self) -> usize {
        self.bw
    }

    fn regularise(&self, d: f64, sign: i8, hints: bool, info: &mut FactorInfo) -> f64 {
        regularise_pivot(d, sign, hints, self.delta, self.eps, info)
    }
}

impl KktFactor for BandedLdlt {
    fn factor(&mut self, values: &[f64], sign_hints: bool) -> Result<FactorInfo, FactorError> {
        let (n, nb, w) = (self.n, self.n_band, self.bw + 1);
        let nr = n - nb;
        self.band.fill(0.0);
        self.border.fill(0.0);
        for c in 0..n {
            for idx in self.col_ptr[c]..self.col_ptr[c + 1] {
                let r = self.row_idx[idx];
                if r < nb {
                    self.band[c * w + (r - c)] = values[idx];
                } else {
                    self.border[(r - nb) * n + c] = values[idx];
                }
            }
        }
        let mut info = FactorInfo::default();
        let bw = self.bw;
        for j in 0..nb {
            let d = self.regularise(self.band[j * w], self.signs[j], sign_hints, &mut info);
            if !d.is_finite() {
                return Err(FactorError::ZeroPivot { index: j });
            }
            self.d[j] = d;
            let m = bw.min(nb - 1 - j);
            let (head, tail) = self.band.split_at_mut((j + 1) * w);
            let col_j = &mut head[j * w..];
            let l_col = &mut self.l_col[..=m];
            col_j[0] = 1.0;
            let inv_d = 1.0 / d;
            for (l, a) in l_col[1..].iter_mut().zip(&col_j[1..=m]) {
                *l = a * inv_d;
            }
            let l_border = &mut self.l_border[..nr];
            for (r, l) in l_border.iter_mut().enumerate() {
                *l = self.border[r * n + j] * inv_d;
            }
            // Band update: column k = j + t loses l_s d l_t for rows j + s, s ≥ t. About
            // half of the band stays structurally zero (dynamics Jacobians, diagonal
            // Hessians), so only the nonzero multipliers take part.
            let mut nnz = 0;
            for t in 1..=m {
                if l_col[t] != 0.0 {
                    self.nz_idx[nnz] = t;
                    nnz += 1;
                }
            }
            let nz_idx = &self.nz_idx[..nnz];
            for (a_i, &t) in nz_idx.iter().enumerate() {
                let f = d * l_col[t];
                let col = &mut tail[(t - 1) * w..(t - 1) * w + (m - t + 1)];
                for &s in &nz_idx[a_i..] {
                    col[s - t] -= f * l_col[s];
                }
            }
            // Border update: rows of p lose l_r d l_t in band columns and in the tail block.
            for r in 0..nr {
                let f = d * l_border[r];
                if f == 0.0 {
                    continue;
                }
                let row = &mut self.border[r * n..(r + 1) * n];
                for (a, l) in row[j + 1..=j + m].iter_mut().zip(&l_col[1..]) {
                    *a -= f * l;
                }
                for (a, l) in row[nb..=nb + r].iter_mut().zip(&l_border[..=r]) {
                    *a -= f * l;
                }
            }
            col_j[1..=m].copy_from_slice(&l_col[1..]);
            for (r, l) in l_border.iter().enumerate() {
                self.border[r * n + j] = *l;
            }
        }
        // Dense LDLᵀ of the tail block (lower triangle in border[r][nb + c], c ≤ r).
        for jj in 0..nr {
            let j = nb + jj;
            let d = self.regularise(
                self.border[jj * n + j],
                self.signs[j],
                sign_hints,
                &mut info,
            );
            if !d.is_finite() {
                return Err(FactorError::ZeroPivot { index: j });
            }
            self.d[j] = d;
            for r in jj + 1..nr {
                let l = self.border[r * n + j] / d;
                for c in jj + 1..=r {
                    let lc = self.border[c * n + j] / d;
                    self.border[r * n + nb + c] -= l * d * lc;
                }
                self.l_border[r] = l;
            }
            for r in jj + 1..nr {
                self.border[r * n + j] = self.l_border[r];
            }
        }
        info.negative_pivots = Some(self.d.iter().filter(|&&v| v < 0.0).count());
        Ok(info)
    }

    fn solve(&mut self, rhs: &mut [f64]) {
        let (n, nb, w) = (self.n, self.n_band, self.bw + 1);
        let nr = n - nb;
        // Forward: L y = b.
        for j in 0..nb {
            let v = rhs[j];
            if v != 0.0 {
                let m = self.bw.min(nb - 1 - j);
                let col = &self.band[j * w + 1..j * w + 1 + m];
                for (x, l) in rhs[j + 1..=j + m].iter_mut().zip(col) {
                    *x -= l * v;
                }
            }
        }
        for r in 0..nr {
            let row = &self.border[r * n..r * n + nb + r];
            let acc: f64 = row.iter().zip(&rhs[..nb + r]).map(|(l, y)| l * y).sum();
            rhs[nb + r] -= acc;
        }
        // Diagonal.
        for (x, d) in rhs.iter_mut().zip(&self.d) {
            *x /= d;
        }
        // Backward: Lᵀ x = y.
        for r in (0..nr).rev() {
            let v = rhs[nb + r];
            let row = &self.border[r * n..r * n + nb + r];
            for (x, l) in rhs[..nb + r].iter_mut().zip(row) {
                *x -= l * v;
            }
        }
        for j in (0..nb).rev() {
            let m = self.bw.min(nb - 1 - j);
            let col = &self.band[j * w + 1..j * w + 1 + m];
            let acc: f64 = col
                .iter()
                .zip(&rhs[j + 1..=j + m])
                .map(|(l, x)| l * x)
                .sum();
            rhs[j] -= acc;
        }
    }
}
