//! Comparison with scikit-learn 1.9.1 on the fixtures written by
//! `fixtures/make_fixtures.py` (run by hand; see its docstring).
#![deny(clippy::float_cmp)]
#![allow(clippy::unwrap_used)] // test helpers outside #[test] fns

use dmpc_gp::{Dataset, GaussianProcess, Kernel, PriorMean};
use serde::Deserialize;

#[derive(Debug, Deserialize)]
#[allow(dead_code)]
pub struct Fixture {
    pub name: String,
    pub prior_mean: String,
    pub prior_mean_value: f64,
    pub inputs: Vec<Vec<f64>>,
    pub targets: Vec<f64>,
    pub log_theta: Vec<f64>,
    pub log_bounds: Vec<[f64; 2]>,
    pub lml: f64,
    pub lml_grad: Vec<f64>,
    pub queries: Vec<Vec<f64>>,
    pub mean: Vec<f64>,
    pub std: Vec<f64>,
    pub latent_var: Vec<f64>,
    pub fitted_log_theta: Vec<f64>,
    pub fitted_lml: f64,
    pub fit_restarts: usize,
}

/// Our restarts for the nine-parameter sum kernel, whose likelihood is multimodal:
/// with scikit-learn's 3 (and up to 12) of our own random starts the best optimum is
/// a local one at 26.80 (projected gradient 2e-6); 30 starts find scikit-learn's.
const SUM_RESTARTS: usize = 30;

pub const CASES: [&str; 6] = [
    "se_ard",
    "se_ard_data_mean",
    "matern32_ard",
    "matern52_ard",
    "periodic_se",
    "sum_se_matern52",
];

pub fn load(name: &str) -> Fixture {
    let path = format!("{}/fixtures/{name}.json", env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(&path).unwrap();
    serde_json::from_str(&text).unwrap()
}

/// Our kernel and noise variance for a fixture at natural hyperparameters `p`
/// (scikit-learn's order), plus the index map from scikit-learn's theta into ours
/// (`None` for our fixed period).
pub fn kernel_for(name: &str, p: &[f64]) -> (Kernel, f64, Vec<Option<usize>>) {
    match name {
        "se_ard" | "se_ard_data_mean" => (
            Kernel::se_ard(p[0], &p[1..4]),
            p[4],
            (0..5).map(Some).collect(),
        ),
        "matern32_ard" => (
            Kernel::matern32_ard(p[0], &p[1..4]),
            p[4],
            (0..5).map(Some).collect(),
        ),
        "matern52_ard" => (
            Kernel::matern52_ard(p[0], &p[1..4]),
            p[4],
            (0..5).map(Some).collect(),
        ),
        // ours: [c, ℓ_per, period, ℓ0, ℓ1, noise]; sklearn's period is fixed at 2.
        "periodic_se" => (
            Kernel::periodic_se(p[0], p[1], 2.0, 2, &p[2..4], &[0, 1]),
            p[4],
            vec![Some(0), Some(1), None, Some(2), Some(3), Some(4)],
        ),
        "sum_se_matern52" => (
            Kernel::se_ard(p[0], &p[1..4]) + Kernel::matern52_ard(p[4], &p[5..8]),
            p[8],
            (0..9).map(Some).collect(),
        ),
        _ => panic!("unknown case {name}"),
    }
}

pub fn prior(f: &Fixture) -> PriorMean {
    match f.prior_mean.as_str() {
        "zero" => PriorMean::Zero,
        "data_mean" => PriorMean::DataMean,
        other => panic!("unknown prior {other}"),
    }
}

fn build(f: &Fixture) -> GaussianProcess {
    let p: Vec<f64> = f.log_theta.iter().map(|t| t.exp()).collect();
    let (kernel, noise, _) = kernel_for(&f.name, &p);
    let data = Dataset::new(&f.inputs, &f.targets).unwrap();
    GaussianProcess::builder(kernel, data)
        .noise_variance(noise)
        .prior_mean(prior(f))
        .build()
        .unwrap()
}

fn rel_err(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-300)
}

#[test]
fn log_marginal_likelihood_matches_sklearn() {
    for name in CASES {
        let f = load(name);
        let gp = build(&f);
        assert!(gp.jitter().abs() < 1e-300, "{name}: jitter was needed");
        let lml = gp.log_marginal_likelihood();
        assert!(
            rel_err(lml, f.lml) <= 1e-9,
            "{name}: lml {lml} vs sklearn {}",
            f.lml
        );
    }
}

#[test]
fn log_marginal_likelihood_gradient_matches_sklearn() {
    for name in CASES {
        let f = load(name);
        let gp = build(&f);
        let (lml, grad) = gp.log_marginal_likelihood_gradient().unwrap();
        assert!(rel_err(lml, f.lml) <= 1e-9, "{name}");
        let p: Vec<f64> = f.log_theta.iter().map(|t| t.exp()).collect();
        let (_, _, map) = kernel_for(name, &p);
        let scale = f.lml_grad.iter().fold(1.0_f64, |m, g| m.max(g.abs()));
        let mut sk = 0;
        for (ours, idx) in map.iter().enumerate() {
            if idx.is_some() {
                let err = (grad[ours] - f.lml_grad[sk]).abs();
                assert!(
                    err <= 1e-8 * scale,
                    "{name}: dlml/dtheta[{ours}] = {} vs sklearn {}",
                    grad[ours],
                    f.lml_grad[sk]
                );
                sk += 1;
            }
        }
    }
}

#[test]
fn posterior_mean_and_variance_match_sklearn() {
    for name in CASES {
        let f = load(name);
        let gp = build(&f);
        let mut ws = gp.workspace(&[0, 1]).unwrap();
        let noise = gp.noise_variance();
        for (i, q) in f.queries.iter().enumerate() {
            let (mu, var) = gp.mean_and_variance(q, &mut ws).unwrap();
            assert!(
                (mu - f.mean[i]).abs() <= 1e-9,
                "{name}[{i}]: mean {mu} vs {}",
                f.mean[i]
            );
            assert!(
                (var - f.latent_var[i]).abs() <= 1e-9,
                "{name}[{i}]: latent var {var} vs {}",
                f.latent_var[i]
            );
            // scikit-learn's std includes the WhiteKernel noise.
            let sd = (var + noise).max(0.0).sqrt();
            assert!(
                (sd - f.std[i]).abs() <= 1e-9,
                "{name}[{i}]: predictive std {sd} vs {}",
                f.std[i]
            );
            // The derivative path gives the same values.
            let p = gp.posterior_derivatives(q, &mut ws).unwrap();
            assert!((p.mean.value - mu).abs() <= 1e-12);
            assert!((p.variance.value - var).abs() <= 1e-12);
            assert!((gp.mean(q, &mut ws).unwrap() - mu).abs() <= 1e-12);
        }
        // batch path
        let flat: Vec<f64> = f.queries.iter().flatten().copied().collect();
        let mut means = vec![0.0; f.queries.len()];
        let mut vars = vec![0.0; f.queries.len()];
        gp.predict_batch(&flat, &mut means, Some(&mut vars), &mut ws)
            .unwrap();
        for i in 0..means.len() {
            assert!((means[i] - f.mean[i]).abs() <= 1e-9);
            assert!((vars[i] - f.latent_var[i]).abs() <= 1e-9);
        }
    }
}

#[test]
fn fitted_optimum_is_at_least_sklearns() {
    use dmpc_gp::{FitSettings, HyperBound, fit};
    for name in CASES {
        let f = load(name);
        let p: Vec<f64> = f.log_theta.iter().map(|t| t.exp()).collect();
        let (kernel, noise, map) = kernel_for(name, &p);
        let bounds: Vec<HyperBound> = map
            .iter()
            .map(|idx| match idx {
                Some(i) => HyperBound::Range {
                    lower: f.log_bounds[*i][0].exp(),
                    upper: f.log_bounds[*i][1].exp(),
                },
                None => HyperBound::Fixed,
            })
            .collect();
        let data = Dataset::new(&f.inputs, &f.targets).unwrap();
        let builder = GaussianProcess::builder(kernel, data)
            .noise_variance(noise)
            .prior_mean(prior(&f));
        let settings = FitSettings {
            restarts: if name == "sum_se_matern52" {
                SUM_RESTARTS
            } else {
                f.fit_restarts
            },
            seed: 1,
            bounds: Some(bounds),
            ..FitSettings::default()
        };
        let out = fit(builder, &settings).unwrap();
        assert!(
            out.log_marginal_likelihood >= f.fitted_lml - 1e-6,
            "{name}: our fitted lml {} < sklearn's {}; restarts {:#?}",
            out.log_marginal_likelihood,
            f.fitted_lml,
            out.restarts
        );
        // Same optimum: the fitted log-hyperparameters agree with scikit-learn's.
        let ours = out.gp.log_hyperparameters();
        let mut sk = 0;
        for (i, idx) in map.iter().enumerate() {
            if idx.is_some() {
                let diff = (ours[i] - f.fitted_log_theta[sk]).abs();
                assert!(
                    diff < 2e-3,
                    "{name}: fitted log theta[{i}] {} vs sklearn {}",
                    ours[i],
                    f.fitted_log_theta[sk]
                );
                sk += 1;
            }
        }
        // Re-evaluating the reported optimum gives the same likelihood.
        let (lml, _) = out.gp.log_marginal_likelihood_gradient().unwrap();
        assert!((lml - out.log_marginal_likelihood).abs() < 1e-9);
        eprintln!(
            "{name}: ours {:.9} sklearn {:.9}",
            out.log_marginal_likelihood, f.fitted_lml
        );
    }
}
