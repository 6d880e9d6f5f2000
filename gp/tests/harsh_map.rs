//! The harsh wave map of MODEL.md §3 and §4 learned from 50 Latin-hypercube points.
//!
//! `θ(q, t) = A (qx + b) sin(π (T0 + t + qx))` degrees with A = 8, b = 3.5, T0 = 5,
//! target `f_w = θ²` in rad² (β = 0, so the tilt is |θ|), GP input
//! `a = [qx, qy, t_w]`, `t_w = t mod 2`. (The dmpc crate will own this formula.)
#![deny(clippy::float_cmp)]
#![allow(clippy::unwrap_used)] // test helpers outside #[test] fns

use dmpc_gp::{
    Dataset, FitSettings, GaussianProcess, HyperBound, InputPeriod, Kernel, PriorMean, fit,
    latin_hypercube,
};
use rand::rngs::ChaCha8Rng;
use rand::{RngExt, SeedableRng};

const A_DEG: f64 = 8.0;
const B: f64 = 3.5;
const T0: f64 = 5.0;
const T_W: f64 = 2.0;

fn tilt_deg(qx: f64, t: f64) -> f64 {
    A_DEG * (qx + B) * (std::f64::consts::PI * (T0 + t + qx)).sin()
}

fn f_w(qx: f64, t: f64) -> f64 {
    tilt_deg(qx, t).to_radians().powi(2)
}

/// Standard normal by Box–Muller.
fn normal(rng: &mut ChaCha8Rng) -> f64 {
    let u1: f64 = 1.0 - rng.random::<f64>();
    let u2: f64 = rng.random();
    (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
}

/// 50 LHS points over qx, qy ∈ [−0.5, 0.5], t_w ∈ [0, 2), targets measured with
/// σ = 0.5° noise on the tilt angle.
fn training_data() -> Dataset {
    let x = latin_hypercube(50, &[-0.5, -0.5, 0.0], &[0.5, 0.5, T_W], 2024).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let y: Vec<f64> = x
        .chunks_exact(3)
        .map(|a| {
            (tilt_deg(a[0], a[2]) + 0.5 * normal(&mut rng))
                .to_radians()
                .powi(2)
        })
        .collect();
    Dataset::from_flat(3, x, y).unwrap()
}

/// Held-out points `[qx, qy, t]` with t in `[t_lo, t_hi)`.
fn held_out(n: usize, t_lo: f64, t_hi: f64, seed: u64) -> Vec<[f64; 3]> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            [
                rng.random::<f64>() - 0.5,
                rng.random::<f64>() - 0.5,
                t_lo + (t_hi - t_lo) * rng.random::<f64>(),
            ]
        })
        .collect()
}

fn rmse(gp: &GaussianProcess, pts: &[[f64; 3]]) -> f64 {
    let mut ws = gp.workspace(&[]).unwrap();
    let se: f64 = pts
        .iter()
        .map(|p| (gp.mean(p, &mut ws).unwrap() - f_w(p[0], p[2])).powi(2))
        .sum();
    (se / pts.len() as f64).sqrt()
}

fn spread(pts: &[[f64; 3]]) -> f64 {
    let v: Vec<f64> = pts.iter().map(|p| f_w(p[0], p[2])).collect();
    let m = v.iter().sum::<f64>() / v.len() as f64;
    (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / v.len() as f64).sqrt()
}

fn settings() -> FitSettings {
    FitSettings {
        restarts: 4,
        seed: 3,
        ..FitSettings::default()
    }
}

#[test]
fn se_kernel_predicts_held_out_points_of_the_harsh_map() {
    let data = training_data();
    let var = data.targets().iter().map(|y| y * y).sum::<f64>() / data.len() as f64;
    let builder = GaussianProcess::builder(Kernel::se_ard(var, &[0.3, 0.3, 0.3]), data)
        .noise_variance(1e-4)
        .prior_mean(PriorMean::DataMean)
        .input_period(Some(InputPeriod {
            dim: 2,
            period: T_W,
        }));
    let out = fit(builder, &settings()).unwrap();
    let gp = &out.gp;
    let pts = held_out(400, 0.0, T_W, 99);
    let e = rmse(gp, &pts);
    let s = spread(&pts);
    eprintln!(
        "SE: RMSE {e:.4} rad² (map std {s:.4} rad², ratio {:.3}); hyperparameters {:?}",
        e / s,
        gp.log_hyperparameters()
            .iter()
            .map(|t| t.exp())
            .collect::<Vec<_>>()
    );
    assert!(e < RMSE_MAX, "SE RMSE {e} rad² (map spread {s})");
    assert!(e < 0.25 * s, "SE RMSE {e} vs map spread {s}");
    // With the input period set, later periods are the same map (t_w = t mod 2).
    let later = shifted(&pts, 3.0 * T_W);
    assert!((rmse(gp, &later) - e).abs() < 1e-9);
}

/// The held-out RMSE the tests require (measured: 0.0197 rad² with SE, 0.0188 rad²
/// with periodic x SE; the target noise alone is about 2|θ|σ ≈ 0.009 rad²).
const RMSE_MAX: f64 = 0.025;

fn shifted(pts: &[[f64; 3]], dt: f64) -> Vec<[f64; 3]> {
    pts.iter().map(|p| [p[0], p[1], p[2] + dt]).collect()
}

#[test]
fn periodic_se_kernel_predicts_later_periods_without_wrapping() {
    let data = training_data();
    let var = data.targets().iter().map(|y| y * y).sum::<f64>() / data.len() as f64;
    let kernel = Kernel::periodic_se(var, 1.0, T_W, 2, &[0.3, 0.3], &[0, 1]);
    let builder = GaussianProcess::builder(kernel, data.clone())
        .noise_variance(1e-4)
        .prior_mean(PriorMean::DataMean);
    // Period fixed at T_w; everything else fitted within scikit-learn's default box.
    let r = HyperBound::Range {
        lower: 1e-5,
        upper: 1e5,
    };
    let out = fit(
        builder,
        &FitSettings {
            bounds: Some(vec![r, r, HyperBound::Fixed, r, r, r]),
            ..settings()
        },
    )
    .unwrap();
    let gp = &out.gp;
    assert!(gp.input_period().is_none());
    let first = held_out(400, 0.0, T_W, 99);
    let later = held_out(400, 2.0, 8.0, 97);
    let s = spread(&first);
    let (e_first, e_later) = (rmse(gp, &first), rmse(gp, &later));
    eprintln!(
        "periodic x SE: RMSE {e_first:.4} rad² in the training period, {e_later:.4} rad² over \
         t in [2, 8) (map std {s:.4}); hyperparameters {:?}",
        gp.log_hyperparameters()
            .iter()
            .map(|t| t.exp())
            .collect::<Vec<_>>()
    );
    assert!(e_first < RMSE_MAX, "{e_first} vs {s}");
    assert!(e_later < RMSE_MAX, "{e_later} vs {s}");
    // Exactly periodic in raw time: the same points two and ten periods later.
    for k in [1.0, 5.0] {
        assert!((rmse(gp, &shifted(&first, k * T_W)) - e_first).abs() < 1e-9);
    }

    // An SE kernel on raw time without the wrap does not extrapolate: far from the
    // data it reverts to the prior mean.
    let se =
        GaussianProcess::builder(Kernel::se_ard(var, &[0.3, 0.3, 0.3]), data).noise_variance(1e-4);
    let se = fit(se, &settings()).unwrap().gp;
    let e_se_later = rmse(&se, &held_out(400, 4.0, 8.0, 96));
    eprintln!("SE without wrap: RMSE {e_se_later:.4} rad² over t in [4, 8)");
    assert!(e_se_later > 3.0 * e_later);
}
