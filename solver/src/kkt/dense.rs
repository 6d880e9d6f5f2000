//! Small dense kernels for the stage-structured factorisation, written so that LLVM
//! vectorises them at the baseline x86-64 target (SSE2) and wider where enabled: fixed
//! block widths as const generics, slices sliced to one length up front (so the bounds
//! checks leave the loops), and reductions split over independent accumulators (a single
//! floating-point accumulator cannot be vectorised without reassociation).

/// Four consecutive rows of a column: the unit of the stage-structured kernels (two SSE2
/// or one AVX register), so that loops have no remainder.
pub(crate) type Chunk = [f64; 4];

/// `dst[i] -= Σ_q w[q] · l[q][i]` over whole chunks: a rank-`B` update of one column
/// (`B ≤ 4` pivots at once, so the column is loaded and stored once for `B` pivots).
#[inline(always)]
pub(crate) fn sub_rank<const B: usize>(dst: &mut [Chunk], l: [&[Chunk]; B], w: [f64; B]) {
    // An element loop over the flattened chunks: LLVM vectorises it along the rows, and
    // the length is a multiple of four (a chunk loop gets vectorised across chunks with
    // lane shuffles instead).
    let dst = dst.as_flattened_mut();
    let n = dst.len();
    let l = l.map(|c| &c.as_flattened()[..n]);
    for i in 0..n {
        let mut acc = l[0][i] * w[0];
        for q in 1..B {
            acc += l[q][i] * w[q];
        }
        dst[i] -= acc;
    }
}

/// `[Σ_i l[q][i] · y[i]]_q` over whole chunks, for `B` columns at once.
#[inline(always)]
pub(crate) fn dots<const B: usize>(l: [&[Chunk]; B], y: &[Chunk]) -> [f64; B] {
    let n = y.len();
    let l = l.map(|c| &c[..n]);
    let mut acc = [[0.0; 4]; B];
    for i in 0..n {
        for q in 0..B {
            for r in 0..4 {
                acc[q][r] += l[q][i][r] * y[i][r];
            }
        }
    }
    acc.map(|a| (a[0] + a[2]) + (a[1] + a[3]))
}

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
        let n = 3;
        let cols: Vec<Vec<Chunk>> = (0..4)
            .map(|q| {
                (0..n)
                    .map(|i| std::array::from_fn(|r| ((4 * i + r) * 7 + q * 3) as f64 * 0.1 - 1.0))
                    .collect()
            })
            .collect();
        let w = [0.5, -1.5, 2.0, 0.25];
        let mut dst: Vec<Chunk> = (0..n)
            .map(|i| std::array::from_fn(|r| (4 * i + r) as f64))
            .collect();
        let mut naive = dst.clone();
        sub_rank(
            &mut dst,
            [&cols[0][..], &cols[1][..], &cols[2][..], &cols[3][..]],
            w,
        );
        for i in 0..n {
            for r in 0..4 {
                for q in 0..4 {
                    naive[i][r] -= w[q] * cols[q][i][r];
                }
                assert!((dst[i][r] - naive[i][r]).abs() < 1e-12);
            }
        }
        let y: Vec<Chunk> = (0..n)
            .map(|i| std::array::from_fn(|r| 1.0 / (4 * i + r + 1) as f64))
            .collect();
        let d = dots([&cols[0][..], &cols[3][..]], &y);
        for (k, q) in [0, 3].into_iter().enumerate() {
            let s: f64 = (0..n)
                .map(|i| (0..4).map(|r| cols[q][i][r] * y[i][r]).sum::<f64>())
                .sum();
            assert!((d[k] - s).abs() < 1e-12);
        }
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
