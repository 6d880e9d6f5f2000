//! Order statistics and interval estimates: the one definition of each that the crate,
//! the CLI and the tests use.
//!
//! - [`quantile`]: the linear-interpolation sample quantile (Hyndman & Fan 1996, type 7;
//!   R's default, NumPy's `linear`). For sorted `x₀ ≤ … ≤ xₙ₋₁` and `q ∈ [0, 1]`,
//!
//!   ```text
//!   h = q·(n − 1),   Q(q) = (1 − f)·x⌊h⌋ + f·x⌊h⌋₊₁,   f = h − ⌊h⌋
//!   ```
//!
//!   so `Q(0) = x₀`, `Q(1) = xₙ₋₁` and `Q(½)` is the usual median.
//! - [`median`]: `Q(½)` of the finite values of any collection.
//! - [`wilson_interval`]: the Wilson (1927) score interval of a binomial proportion.
//! - [`bootstrap_median_interval`], [`bootstrap_reduction_interval`]: percentile-bootstrap
//!   intervals (Efron 1979): the `α/2` and `1 − α/2` quantiles (by [`quantile`]) of the
//!   statistic over resamples drawn with replacement, α = 5 %.
//!
//! NaN and empty inputs: every function returns NaN (or a NaN pair) rather than panicking
//! when there is nothing to estimate from; each function's doc says which inputs those are.
//! This module is a leaf: it uses nothing else of the crate.

use rand::rngs::ChaCha8Rng;
use rand::{RngExt, SeedableRng};

/// The `q`-th quantile of ascending-sorted data by linear interpolation (type 7, the
/// formula in the module docs).
///
/// `q` is clamped to `[0, 1]`. NaN for empty data or a NaN `q`. The data must be sorted
/// ascending (e.g. by [`f64::total_cmp`], which puts NaNs last); a NaN among the values
/// used propagates into the result.
#[must_use]
pub fn quantile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() || q.is_nan() {
        return f64::NAN;
    }
    let h = q.clamp(0.0, 1.0) * (sorted.len() - 1) as f64;
    let (i, frac) = (h.floor() as usize, h - h.floor());
    match sorted.get(i + 1) {
        Some(&next) if frac > 0.0 => sorted[i] * (1.0 - frac) + next * frac,
        _ => sorted[i],
    }
}

/// The finite values of `values`, sorted ascending (NaN and ±∞ dropped).
#[must_use]
pub fn sorted_finite(values: impl IntoIterator<Item = f64>) -> Vec<f64> {
    let mut v: Vec<f64> = values.into_iter().filter(|x| x.is_finite()).collect();
    v.sort_by(f64::total_cmp);
    v
}

/// The median `Q(½)` of the finite values of `values`: the middle value for an odd count,
/// the mean of the two middle values for an even one. NaN and ±∞ are dropped first (a
/// trial without a touchdown records a NaN tilt); NaN if no finite value remains.
#[must_use]
pub fn median(values: impl IntoIterator<Item = f64>) -> f64 {
    quantile(&sorted_finite(values), 0.5)
}

/// The two-sided 95 % quantile of the standard normal, `z = Φ⁻¹(0.975)`.
pub const Z_95: f64 = 1.959_963_984_540_054;

/// The Wilson score interval of a success rate from `successes` of `trials` at the normal
/// quantile `z` (Wilson 1927; [`Z_95`] for 95 %): with `p̂ = k/n`,
///
/// ```text
/// centre = (p̂ + z²/2n) / (1 + z²/n),   half-width = z/(1 + z²/n) · √(p̂(1 − p̂)/n + z²/4n²)
/// ```
///
/// clamped to [0, 1]. Unlike `p̂ ± z√(p̂(1−p̂)/n)` it stays inside [0, 1] and is not empty at
/// 0/n or n/n. `successes` above `trials` count as `trials`. `(NaN, NaN)` without trials.
#[must_use]
pub fn wilson_interval(successes: usize, trials: usize, z: f64) -> (f64, f64) {
    if trials == 0 {
        return (f64::NAN, f64::NAN);
    }
    let (k, n) = (successes.min(trials) as f64, trials as f64);
    let p = k / n;
    let z2 = z * z;
    let d = 1.0 + z2 / n;
    let centre = (p + z2 / (2.0 * n)) / d;
    let half = z / d * (p * (1.0 - p) / n + z2 / (4.0 * n * n)).sqrt();
    ((centre - half).max(0.0), (centre + half).min(1.0))
}

fn nan_pair() -> [f64; 2] {
    [f64::NAN; 2]
}

/// The 2.5 % and 97.5 % quantiles of `stats` (sorted in place).
fn percentile_interval(stats: &mut [f64]) -> [f64; 2] {
    stats.sort_by(f64::total_cmp);
    [quantile(stats, 0.025), quantile(stats, 0.975)]
}

/// A resample with replacement of `x` into `out`, sorted.
fn resample(x: &[f64], rng: &mut ChaCha8Rng, out: &mut Vec<f64>) {
    out.clear();
    out.extend((0..x.len()).map(|_| x[rng.random_range(0..x.len())]));
    out.sort_by(f64::total_cmp);
}

/// The 95 % percentile-bootstrap interval of the median of `x`: the 2.5 % and 97.5 %
/// quantiles of the medians of `resamples` resamples of `x` with replacement, drawn from
/// a ChaCha8 stream seeded with `seed` (so the interval is reproducible).
///
/// With five values it is the whole range of the data (the median of a resample is the
/// smallest value with probability 5.8 % > 2.5 %). `[NaN, NaN]` for no values or no
/// resamples. `x` should be finite (see [`sorted_finite`]).
#[must_use]
pub fn bootstrap_median_interval(x: &[f64], resamples: usize, seed: u64) -> [f64; 2] {
    if x.is_empty() || resamples == 0 {
        return nan_pair();
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut buf = Vec::with_capacity(x.len());
    let mut stats: Vec<f64> = (0..resamples)
        .map(|_| {
            resample(x, &mut rng, &mut buf);
            quantile(&buf, 0.5)
        })
        .collect();
    percentile_interval(&mut stats)
}

/// The 95 % percentile-bootstrap interval of the reduction `1 − median(x) / median(c)`,
/// `x` and `c` resampled independently (they are different trials). Resamples whose
/// `median(c)` is not positive are skipped; `[NaN, NaN]` if every one is, or if either
/// sample is empty or `resamples` is zero.
#[must_use]
pub fn bootstrap_reduction_interval(x: &[f64], c: &[f64], resamples: usize, seed: u64) -> [f64; 2] {
    if x.is_empty() || c.is_empty() || resamples == 0 {
        return nan_pair();
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (mut bx, mut bc) = (Vec::with_capacity(x.len()), Vec::with_capacity(c.len()));
    let mut stats: Vec<f64> = (0..resamples)
        .filter_map(|_| {
            resample(x, &mut rng, &mut bx);
            resample(c, &mut rng, &mut bc);
            let m = quantile(&bc, 0.5);
            (m > 0.0).then(|| 1.0 - quantile(&bx, 0.5) / m)
        })
        .collect();
    if stats.is_empty() {
        return nan_pair();
    }
    percentile_interval(&mut stats)
}

#[cfg(test)]
#[allow(clippy::float_cmp)] // exact values by construction
mod tests {
    use super::*;

    #[test]
    fn quantiles_are_type_7_as_in_r_and_numpy() {
        // NumPy's `percentile` documentation: a = [[10, 7, 4], [3, 2, 1]], 50th → 3.5.
        let a = sorted_finite([10.0, 7.0, 4.0, 3.0, 2.0, 1.0]);
        assert_eq!(quantile(&a, 0.5), 3.5);
        // R: quantile(1:4, c(.25, .75)) → 1.75, 3.25; quantile(1:10, .95) → 9.55.
        let four = [1.0, 2.0, 3.0, 4.0];
        assert_eq!(quantile(&four, 0.25), 1.75);
        assert_eq!(quantile(&four, 0.75), 3.25);
        let ten: Vec<f64> = (1..=10).map(f64::from).collect();
        assert!((quantile(&ten, 0.95) - 9.55).abs() < 1e-12);
        // The ends and the clamp.
        assert_eq!(quantile(&four, 0.0), 1.0);
        assert_eq!(quantile(&four, 1.0), 4.0);
        assert_eq!(quantile(&four, -3.0), 1.0);
        assert_eq!(quantile(&four, 7.0), 4.0);
        assert_eq!(quantile(&[2.5], 0.3), 2.5);
        // Nothing to estimate from.
        assert!(quantile(&[], 0.5).is_nan());
        assert!(quantile(&four, f64::NAN).is_nan());
    }

    #[test]
    fn the_median_drops_non_finite_values_and_averages_the_middle_pair() {
        assert_eq!(median([3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(vec![4.0, 1.0, 3.0, 2.0]), 2.5);
        assert_eq!(
            median([5.0, f64::NAN, 1.0, f64::INFINITY, 3.0, f64::NEG_INFINITY]),
            3.0
        );
        assert!(median([f64::NAN, f64::INFINITY]).is_nan());
        assert!(median(Vec::new()).is_nan());
        assert_eq!(sorted_finite([2.0, f64::NAN, -1.0]), vec![-1.0, 2.0]);
    }

    /// `P(median of a resample ≤ x_k)` for `n` (odd) distinct values: at least `(n+1)/2`
    /// of the `n` draws are among the `k` smallest.
    fn exact_median_cdf(n: u64, k: u64) -> f64 {
        let p = k as f64 / n as f64;
        let choose = |n: u64, j: u64| (1..=j).fold(1.0, |c, i| c * (n + 1 - i) as f64 / i as f64);
        (n.div_ceil(2)..=n)
            .map(|j| choose(n, j) * p.powi(j as i32) * (1.0 - p).powi((n - j) as i32))
            .sum()
    }

    #[test]
    fn the_bootstrap_median_interval_is_the_exact_bootstrap_distribution_s_quantiles() {
        // Nine distinct values: the bootstrap median is x_k with a binomial law, so its
        // 2.5 % and 97.5 % quantiles are known without resampling.
        let x: Vec<f64> = (1..=9).map(|k| f64::from(k) * 1.5).collect();
        let quantile_k = |q: f64| (1..=9).find(|&k| exact_median_cdf(9, k) >= q).unwrap();
        let (lo, hi) = (quantile_k(0.025), quantile_k(0.975));
        for k in 1..=9 {
            // No CDF step within the Monte Carlo error of the two levels.
            let c = exact_median_cdf(9, k);
            assert!(
                (c - 0.025).abs() > 0.005 && (c - 0.975).abs() > 0.005,
                "{k}: {c}"
            );
        }
        let ci = bootstrap_median_interval(&x, 2000, 11);
        assert_eq!(
            ci,
            [x[lo as usize - 1], x[hi as usize - 1]],
            "k = {lo}, {hi}"
        );
        assert_eq!((lo, hi), (2, 8));
        // Five values: the whole range (P(median = x_1) = 5.8 % > 2.5 %).
        assert!(exact_median_cdf(5, 1) > 0.025 && exact_median_cdf(5, 4) < 0.975);
        let five = [2.0, 3.0, 5.0, 7.0, 11.0];
        assert_eq!(bootstrap_median_interval(&five, 2000, 3), [2.0, 11.0]);
        assert!(bootstrap_median_interval(&[], 100, 3)[0].is_nan());
        assert!(bootstrap_median_interval(&five, 0, 3)[0].is_nan());
    }

    #[test]
    fn the_bootstrap_reduction_interval_holds_the_point_estimate_and_narrows_with_trials() {
        let c: Vec<f64> = (0..40).map(|i| 20.0 + f64::from(i % 7)).collect();
        let x: Vec<f64> = (0..40).map(|i| 5.0 + 0.5 * f64::from(i % 5)).collect();
        let point = 1.0 - median(x.iter().copied()) / median(c.iter().copied());
        let [lo, hi] = bootstrap_reduction_interval(&x, &c, 2000, 5);
        assert!(lo <= point && point <= hi, "{lo} {point} {hi}");
        let [lo5, hi5] = bootstrap_reduction_interval(&x[..5], &c[..5], 2000, 5);
        assert!(hi5 - lo5 > hi - lo, "{lo5}-{hi5} vs {lo}-{hi}");
        // Constant samples: every resample gives the point value exactly.
        let [l, h] = bootstrap_reduction_interval(&[3.0; 4], &[12.0; 6], 50, 1);
        assert_eq!([l, h], [0.75, 0.75]);
        // No cooperative value above zero: no interval.
        assert!(bootstrap_reduction_interval(&x, &[0.0], 100, 5)[0].is_nan());
    }

    #[test]
    fn wilson_intervals_match_newcombe_1998() {
        // Newcombe (1998), Statistics in Medicine 17:857, Table I, method 3 (score), to the
        // four decimals printed there.
        for (k, n, lo, hi) in [
            (81, 263, 0.2553, 0.3662),
            (15, 148, 0.0624, 0.1605),
            (0, 20, 0.0, 0.1611),
            (1, 29, 0.0061, 0.1718),
        ] {
            let (l, h) = wilson_interval(k, n, Z_95);
            assert!(
                (l - lo).abs() < 5e-5 && (h - hi).abs() < 5e-5,
                "{k}/{n}: {l} {h}"
            );
        }
        // The closed forms at the ends: 0/n reaches z²/(n + z²), n/n starts at n/(n + z²).
        let z2 = Z_95 * Z_95;
        let (l, h) = wilson_interval(0, 5, Z_95);
        assert!(l == 0.0 && (h - z2 / (5.0 + z2)).abs() < 1e-15);
        let (l, h) = wilson_interval(5, 5, Z_95);
        assert!((l - 5.0 / (5.0 + z2)).abs() < 1e-15 && h == 1.0);
        assert_eq!(wilson_interval(7, 5, Z_95), wilson_interval(5, 5, Z_95));
        assert!(wilson_interval(0, 0, Z_95).0.is_nan());
    }
}
