//! Small dense vector kernels for the block products, written so that LLVM vectorises
//! them at the baseline x86-64 target (SSE2): slices cut to one length up front (so the
//! bounds checks leave the loops), and reductions split over independent accumulators (a
//! single floating-point accumulator cannot be vectorised without reassociation).

/// `Σ_i a[i] · b[i]` with four partial sums.
#[inline]
pub(crate) fn dot(a: &[f64], b: &[f64]) -> f64 {
    let n = b.len();
    let a = &a[..n];
    let mut acc = [0.0; 4];
    let chunks = n / 4;
    for c in 0..chunks {
        let (ac, bc) = (&a[4 * c..4 * c + 4], &b[4 * c..4 * c + 4]);
        for r in 0..4 {
            acc[r] += ac[r] * bc[r];
        }
    }
    let mut s = (acc[0] + acc[2]) + (acc[1] + acc[3]);
    for i in 4 * chunks..n {
        s += a[i] * b[i];
    }
    s
}

/// `y[i] += alpha · x[i]`.
#[inline]
pub(crate) fn axpy(alpha: f64, x: &[f64], y: &mut [f64]) {
    let n = y.len();
    let x = &x[..n];
    for i in 0..n {
        y[i] += alpha * x[i];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kernels_match_naive_loops() {
        let a: Vec<f64> = (0..11).map(|i| i as f64 - 3.0).collect();
        let b: Vec<f64> = (0..11).map(|i| 1.0 / (i + 1) as f64).collect();
        let s: f64 = a.iter().zip(&b).map(|(x, y)| x * y).sum();
        assert!((dot(&a, &b) - s).abs() < 1e-12);
        let mut z = b.clone();
        axpy(2.0, &a, &mut z);
        for i in 0..11 {
            assert!((z[i] - (b[i] + 2.0 * a[i])).abs() < 1e-15);
        }
    }
}
