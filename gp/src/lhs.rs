//! Latin hypercube sampling over a box.

use rand::rngs::ChaCha8Rng;
use rand::seq::SliceRandom;
use rand::{RngExt, SeedableRng};

use crate::error::{GpError, Result, check_finite};

/// `n` points in the box `[lower, upper]` (one entry per dimension) such that, in
/// every dimension, each of the `n` equal strata `[lo + k h, lo + (k+1) h)`,
/// `h = (upper − lower)/n`, holds exactly one point; the point is uniform inside its
/// stratum and the strata are paired across dimensions by independent random
/// permutations (ChaCha8 seeded with `seed`). Returned row-major (`n × d`).
///
/// ```
/// // MODEL.md §4: 50 points over qx, qy ∈ [−0.5, 0.5], t_w ∈ [0, 2).
/// let x = dmpc_gp::latin_hypercube(50, &[-0.5, -0.5, 0.0], &[0.5, 0.5, 2.0], 7).unwrap();
/// assert_eq!(x.len(), 150);
/// ```
///
/// # Errors
/// [`GpError::Dimension`] if the bounds differ in length, [`GpError::Invalid`] if
/// `n == 0`, a bound is not finite or `lower[j] > upper[j]`.
pub fn latin_hypercube(n: usize, lower: &[f64], upper: &[f64], seed: u64) -> Result<Vec<f64>> {
    if n == 0 {
        return Err(GpError::Invalid {
            field: "n".into(),
            reason: "must be at least 1".into(),
        });
    }
    if lower.len() != upper.len() {
        return Err(GpError::Dimension {
            field: "upper".into(),
            expected: lower.len(),
            got: upper.len(),
        });
    }
    check_finite("lower", lower)?;
    check_finite("upper", upper)?;
    for (j, (l, u)) in lower.iter().zip(upper).enumerate() {
        if l > u {
            return Err(GpError::Invalid {
                field: format!("lower[{j}]"),
                reason: format!("lower bound {l} above upper bound {u}"),
            });
        }
    }
    let d = lower.len();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut out = vec![0.0; n * d];
    let mut perm: Vec<usize> = (0..n).collect();
    for j in 0..d {
        perm.shuffle(&mut rng);
        let h = (upper[j] - lower[j]) / n as f64;
        for (i, &p) in perm.iter().enumerate() {
            let u: f64 = rng.random();
            // Stay inside [lower, upper) even after rounding.
            let v = lower[j] + (p as f64 + u) * h;
            out[i * d + j] = if v >= upper[j] && upper[j] > lower[j] {
                lower[j] + (p as f64) * h
            } else {
                v
            };
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_point_per_stratum_and_reproducible() {
        let (lo, hi) = ([-0.5, -0.5, 0.0], [0.5, 0.5, 2.0]);
        let x = latin_hypercube(50, &lo, &hi, 3).unwrap();
        for j in 0..3 {
            let mut seen = [false; 50];
            for i in 0..50 {
                let v = x[i * 3 + j];
                assert!(v >= lo[j] && v < hi[j]);
                let k = ((v - lo[j]) / (hi[j] - lo[j]) * 50.0).floor() as usize;
                assert!(!seen[k], "stratum {k} of dim {j} hit twice");
                seen[k] = true;
            }
        }
        assert_eq!(x, latin_hypercube(50, &lo, &hi, 3).unwrap());
        assert_ne!(x, latin_hypercube(50, &lo, &hi, 4).unwrap());
    }

    #[test]
    fn bad_boxes_are_errors_naming_the_field() {
        let e = latin_hypercube(0, &[0.0], &[1.0], 0).unwrap_err();
        assert!(
            matches!(&e, GpError::Invalid { field, reason } if field == "n" && reason.contains("at least 1")),
            "{e:?}"
        );
        let e = latin_hypercube(3, &[0.0], &[1.0, 2.0], 0).unwrap_err();
        assert!(
            matches!(&e, GpError::Dimension { field, expected: 1, got: 2 } if field == "upper"),
            "{e:?}"
        );
        let e = latin_hypercube(3, &[0.0, 1.0], &[1.0, 0.0], 0).unwrap_err();
        assert!(
            matches!(&e, GpError::Invalid { field, reason } if field == "lower[1]" && reason == "lower bound 1 above upper bound 0"),
            "{e:?}"
        );
        let e = latin_hypercube(3, &[0.0, 0.0], &[1.0, f64::INFINITY], 0).unwrap_err();
        assert!(
            matches!(&e, GpError::NonFinite { field, value } if field == "upper[1]" && value.is_infinite()),
            "{e:?}"
        );
        let e = latin_hypercube(3, &[f64::NAN], &[0.0], 0).unwrap_err();
        assert!(
            matches!(&e, GpError::NonFinite { field, value } if field == "lower[0]" && value.is_nan()),
            "{e:?}"
        );
    }
}
