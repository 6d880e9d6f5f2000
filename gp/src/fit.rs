//! ML-II hyperparameter fit: maximise `log p(y | X, θ)` over the bounded
//! log-hyperparameters `θ = log [kernel hyperparameters..., σ_ω²]` with the projected
//! L-BFGS of [`BoundedLbfgs`] from the initial hyperparameters and from `restarts`
//! further starts drawn log-uniformly inside the bounds (seeded).

use rand::rngs::ChaCha8Rng;
use rand::{RngExt, SeedableRng};

use crate::error::{GpError, Result};
use crate::gp::{GaussianProcess, GpBuilder, lml_grad_compiled, validate_period};
use crate::optim::{BoundedLbfgs, OptimStatus};

/// Bounds of one hyperparameter (natural units, not logarithms).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum HyperBound {
    /// `lower ≤ θ ≤ upper`, with `0 < lower ≤ upper`.
    Range {
        /// Lower bound (> 0).
        lower: f64,
        /// Upper bound (≥ lower).
        upper: f64,
    },
    /// Kept at its initial value.
    Fixed,
}

/// The most restarts [`fit`] accepts (each is a whole L-BFGS run of O(n³) evaluations).
pub const MAX_RESTARTS: usize = 1000;

/// Settings of [`fit`].
///
/// ```
/// use dmpc_gp::{FitSettings, HyperBound};
/// // Keep the third hyperparameter (e.g. a known period) fixed, bound the others.
/// let r = HyperBound::Range { lower: 1e-4, upper: 1e3 };
/// let s = FitSettings { restarts: 8, seed: 42, bounds: Some(vec![r, r, HyperBound::Fixed, r]), ..FitSettings::default() };
/// assert_eq!(s.restarts, 8);
/// ```
#[derive(Clone, Debug, PartialEq)]
pub struct FitSettings {
    /// Starts in addition to the initial hyperparameters.
    pub restarts: usize,
    /// Seed of the restart generator.
    pub seed: u64,
    /// One bound per hyperparameter in [`GaussianProcess::hyperparameter_names`]
    /// order (kernel's, then the noise variance); `None` uses `default_bound` for all.
    pub bounds: Option<Vec<HyperBound>>,
    /// The bound used when `bounds` is `None` (scikit-learn's default `(1e-5, 1e5)`).
    pub default_bound: HyperBound,
    /// The optimiser.
    pub optimizer: BoundedLbfgs,
}

impl Default for FitSettings {
    fn default() -> Self {
        Self {
            restarts: 5,
            seed: 0,
            bounds: None,
            default_bound: HyperBound::Range {
                lower: 1e-5,
                upper: 1e5,
            },
            optimizer: BoundedLbfgs::default(),
        }
    }
}

/// What one start of the optimiser reached.
#[derive(Clone, Debug, PartialEq)]
pub struct RestartReport {
    /// The starting log-hyperparameters.
    pub start: Vec<f64>,
    /// The log-hyperparameters reached (all of them, fixed ones included).
    pub log_hyperparameters: Vec<f64>,
    /// The log marginal likelihood reached (−∞ if the start was infeasible).
    pub log_marginal_likelihood: f64,
    /// Optimiser iterations.
    pub iterations: usize,
    /// Infinity norm of the projected gradient of `−log p` at the end.
    pub projected_gradient: f64,
    /// Why it stopped (`None` if the start was infeasible).
    pub status: Option<OptimStatus>,
}

/// The fitted GP and what each start reached.
#[derive(Clone, Debug)]
pub struct FitOutcome {
    /// The GP conditioned at the best hyperparameters.
    pub gp: GaussianProcess,
    /// Its log marginal likelihood.
    pub log_marginal_likelihood: f64,
    /// One report per start (the initial hyperparameters first).
    pub restarts: Vec<RestartReport>,
}

/// Where a running fit is, as [`fit_with_progress`] reports it after every likelihood
/// evaluation.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FitProgress {
    /// The start being optimised (0: the initial hyperparameters).
    pub start: usize,
    /// Starts in all (`restarts + 1`).
    pub starts: usize,
    /// Likelihood evaluations so far in this start (each O(n³)).
    pub evaluations: usize,
}

/// Fits the hyperparameters of `builder`'s kernel and noise variance by maximum
/// marginal likelihood, starting from the builder's values, and conditions the GP.
///
/// ```
/// use dmpc_gp::{Dataset, FitSettings, GaussianProcess, Kernel};
/// let x: Vec<Vec<f64>> = (0..20).map(|i| vec![i as f64 / 19.0]).collect();
/// let y: Vec<f64> = x.iter().map(|x| (6.0 * x[0]).sin()).collect();
/// let builder = GaussianProcess::builder(Kernel::se_ard(1.0, &[1.0]), Dataset::new(&x, &y).unwrap());
/// let fit = dmpc_gp::fit(builder, &FitSettings { restarts: 2, ..FitSettings::default() }).unwrap();
/// assert!(fit.log_marginal_likelihood > 30.0);
/// ```
///
/// # Errors
/// [`GpError::TooManyPoints`] beyond [`MAX_EXACT_POINTS`](crate::MAX_EXACT_POINTS)
/// (before anything of size n² is allocated), validation errors of the builder and the
/// settings (naming the field), and [`GpError::FitFailed`] if no start gives a finite
/// likelihood.
pub fn fit(builder: GpBuilder, settings: &FitSettings) -> Result<FitOutcome> {
    fit_with_progress(builder, settings, &mut |_| {})
}

/// [`fit`], calling `progress` after every likelihood evaluation (for a progress bar: a
/// fit of n points costs O(n³) per evaluation).
///
/// ```
/// use dmpc_gp::{Dataset, FitSettings, GaussianProcess, Kernel};
/// let x: Vec<Vec<f64>> = (0..10).map(|i| vec![i as f64 / 9.0]).collect();
/// let y: Vec<f64> = x.iter().map(|x| x[0] * x[0]).collect();
/// let builder = GaussianProcess::builder(Kernel::se_ard(1.0, &[1.0]), Dataset::new(&x, &y).unwrap());
/// let mut last = None;
/// let settings = FitSettings { restarts: 2, ..FitSettings::default() };
/// dmpc_gp::fit_with_progress(builder, &settings, &mut |p| last = Some(p)).unwrap();
/// assert_eq!(last.map(|p| (p.start, p.starts)), Some((2, 3)));
/// ```
///
/// # Errors
/// As [`fit`].
pub fn fit_with_progress(
    builder: GpBuilder,
    settings: &FitSettings,
    progress: &mut dyn FnMut(FitProgress),
) -> Result<FitOutcome> {
    validate_fit(&builder, settings)?;
    let d = builder.data.input_dim();
    let mut kernel = builder.kernel.clone();
    let mut initial: Vec<f64> = kernel.hyperparameters();
    initial.push(builder.noise_variance);
    let names = {
        let mut v = kernel.hyperparameter_names();
        v.push("noise_variance".into());
        v
    };
    let np = initial.len();
    let (free, lo, hi) = free_log_bounds(settings, &names)?;
    let mut inputs = builder.data.inputs().to_vec();
    if let Some(p) = builder.input_period {
        for row in inputs.chunks_exact_mut(d) {
            row[p.dim] = row[p.dim].rem_euclid(p.period);
        }
    }
    let targets = builder.data.targets().to_vec();
    let log_init: Vec<f64> = initial.iter().map(|v| v.ln()).collect();

    let full_theta = |z: &[f64]| {
        let mut th = log_init.clone();
        for (k, &i) in free.iter().enumerate() {
            th[i] = z[k];
        }
        th
    };
    let mut grad_full = vec![0.0; np];
    let starts_total = settings.restarts.saturating_add(1);
    let current = std::cell::Cell::new(FitProgress {
        start: 0,
        starts: starts_total,
        evaluations: 0,
    });
    let mut objective = |z: &[f64], g: &mut [f64]| -> f64 {
        let mut p = current.get();
        p.evaluations += 1;
        current.set(p);
        progress(p);
        let th = full_theta(z);
        let nat: Vec<f64> = th.iter().map(|t| t.exp()).collect();
        if kernel.set_hyperparameters(&nat[..np - 1]).is_err() {
            return f64::INFINITY;
        }
        let Ok(node) = kernel.compile(d) else {
            return f64::INFINITY;
        };
        match lml_grad_compiled(
            &node,
            nat[np - 1],
            builder.prior_mean,
            &inputs,
            &targets,
            d,
            &builder.jitter,
            &mut grad_full,
        ) {
            Ok(lml) => {
                for (k, &i) in free.iter().enumerate() {
                    g[k] = -grad_full[i];
                }
                -lml
            }
            Err(_) => f64::INFINITY,
        }
    };

    let first: Vec<f64> = free
        .iter()
        .enumerate()
        .map(|(k, &i)| log_init[i].clamp(lo[k], hi[k]))
        .collect();
    let starts = start_points(first, settings, &lo, &hi);

    let mut reports = Vec::with_capacity(starts.len());
    let mut best: Option<(f64, Vec<f64>)> = None;
    for (k, z0) in starts.iter().enumerate() {
        current.set(FitProgress {
            start: k,
            starts: starts_total,
            evaluations: 0,
        });
        match settings.optimizer.minimize(&mut objective, z0, &lo, &hi) {
            Ok(r) => {
                let lml = -r.f;
                let th = full_theta(&r.x);
                if best.as_ref().is_none_or(|(b, _)| lml > *b) {
                    best = Some((lml, th.clone()));
                }
                reports.push(RestartReport {
                    start: full_theta(z0),
                    log_hyperparameters: th,
                    log_marginal_likelihood: lml,
                    iterations: r.iterations,
                    projected_gradient: r.projected_gradient,
                    status: Some(r.status),
                });
            }
            Err(_) => reports.push(RestartReport {
                start: full_theta(z0),
                log_hyperparameters: full_theta(z0),
                log_marginal_likelihood: f64::NEG_INFINITY,
                iterations: 0,
                projected_gradient: f64::NAN,
                status: None,
            }),
        }
    }
    let (_, theta) = best.ok_or_else(|| {
        GpError::FitFailed("no start gave a finite log marginal likelihood".into())
    })?;
    let nat: Vec<f64> = theta.iter().map(|t| t.exp()).collect();
    let mut b = builder;
    b.kernel.set_hyperparameters(&nat[..np - 1])?;
    b.noise_variance = nat[np - 1];
    let gp = b.build()?;
    Ok(FitOutcome {
        log_marginal_likelihood: gp.log_marginal_likelihood(),
        gp,
        restarts: reports,
    })
}

/// The size, count and validity checks of [`fit_with_progress`], before anything is
/// allocated.
fn validate_fit(builder: &GpBuilder, settings: &FitSettings) -> Result<()> {
    crate::error::check_exact_size("data", builder.data.len())?;
    if settings.restarts > MAX_RESTARTS {
        return Err(GpError::Invalid {
            field: "fit.restarts".into(),
            reason: format!(
                "{} restarts; at most {MAX_RESTARTS} (each runs a whole optimisation)",
                settings.restarts
            ),
        });
    }
    settings.optimizer.validate()?;
    let d = builder.data.input_dim();
    builder.kernel.validate(d, "kernel")?;
    crate::error::check_positive("noise_variance", builder.noise_variance)?;
    validate_period(builder.input_period, d)?;
    builder.jitter.validate()
}

/// The free hyperparameters (indices into `names`) and their log bounds.
fn free_log_bounds(
    settings: &FitSettings,
    names: &[String],
) -> Result<(Vec<usize>, Vec<f64>, Vec<f64>)> {
    let np = names.len();
    let bounds: Vec<HyperBound> = match &settings.bounds {
        Some(b) => {
            if b.len() != np {
                return Err(GpError::Dimension {
                    field: "fit.bounds".into(),
                    expected: np,
                    got: b.len(),
                });
            }
            b.clone()
        }
        None => vec![settings.default_bound; np],
    };
    let (mut free, mut lo, mut hi) = (Vec::new(), Vec::new(), Vec::new());
    for (i, b) in bounds.iter().enumerate() {
        if let HyperBound::Range { lower, upper } = *b {
            if !(lower > 0.0 && lower.is_finite() && upper.is_finite() && lower <= upper) {
                return Err(GpError::Invalid {
                    field: format!("fit.bounds[{i}] ({})", names[i]),
                    reason: format!("need 0 < lower <= upper < inf, got ({lower}, {upper})"),
                });
            }
            free.push(i);
            lo.push(lower.ln());
            hi.push(upper.ln());
        }
    }
    Ok((free, lo, hi))
}

/// `first`, then `settings.restarts` starts drawn log-uniformly in `[lo, hi]` (seeded).
fn start_points(first: Vec<f64>, settings: &FitSettings, lo: &[f64], hi: &[f64]) -> Vec<Vec<f64>> {
    let mut rng = ChaCha8Rng::seed_from_u64(settings.seed);
    let mut starts: Vec<Vec<f64>> = Vec::with_capacity(settings.restarts + 1);
    starts.push(first);
    for _ in 0..settings.restarts {
        starts.push(
            (0..lo.len())
                .map(|k| lo[k] + (hi[k] - lo[k]) * rng.random::<f64>())
                .collect(),
        );
    }
    starts
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Dataset, Kernel, MAX_EXACT_POINTS, OnlineGp};

    fn data(n: usize) -> Dataset {
        let x: Vec<f64> = (0..n).map(|i| i as f64 / n as f64).collect();
        let y: Vec<f64> = x.iter().map(|x| (6.0 * x).sin()).collect();
        Dataset::from_flat(1, x, y).unwrap()
    }

    #[test]
    fn more_points_than_the_exact_limit_are_refused_before_any_n_squared_allocation() {
        let too_many = MAX_EXACT_POINTS + 1;
        let builder = || GaussianProcess::builder(Kernel::se_ard(1.0, &[0.3]), data(too_many));
        let is_too_many = |e: GpError, field: &str| {
            assert!(
                matches!(&e, GpError::TooManyPoints { field: f, n, max }
                    if f == field && *n == too_many && *max == MAX_EXACT_POINTS),
                "{e:?}"
            );
            // 8 · 2001² bytes = 32.03 MB.
            assert!(e.to_string().contains("32.0 MB"), "{e}");
        };
        is_too_many(builder().build().unwrap_err(), "data");
        is_too_many(fit(builder(), &FitSettings::default()).unwrap_err(), "data");
        let small = GaussianProcess::builder(Kernel::se_ard(1.0, &[0.3]), data(10));
        is_too_many(
            small.clone().capacity(too_many).build().unwrap_err(),
            "capacity",
        );
        let gp = small.build().unwrap();
        is_too_many(OnlineGp::new(gp, too_many).unwrap_err(), "window");
        let e = fit(
            GaussianProcess::builder(Kernel::se_ard(1.0, &[0.3]), data(10)),
            &FitSettings {
                restarts: usize::MAX,
                ..FitSettings::default()
            },
        )
        .unwrap_err();
        assert!(e.to_string().contains("fit.restarts"), "{e}");
    }

    #[test]
    fn a_subsample_keeps_whole_distinct_rows_and_a_fit_reports_progress() {
        let full = data(MAX_EXACT_POINTS + 500);
        let sub = full.subsample(40, 3).unwrap();
        assert_eq!(sub.len(), 40);
        let mut seen: Vec<f64> = sub.inputs().to_vec();
        for (x, y) in sub.inputs().iter().zip(sub.targets()) {
            assert!(((6.0 * x).sin() - y).abs() < 1e-15, "row split: {x} {y}");
        }
        seen.dedup();
        assert_eq!(seen.len(), 40, "a row drawn twice");
        assert!(seen.windows(2).all(|w| w[0] < w[1]), "original order kept");
        assert_ne!(
            sub,
            full.subsample(40, 4).unwrap(),
            "the seed picks the rows"
        );
        let mut reports = Vec::new();
        let settings = FitSettings {
            restarts: 1,
            ..FitSettings::default()
        };
        let builder = GaussianProcess::builder(Kernel::se_ard(1.0, &[0.3]), sub);
        let out = fit_with_progress(builder, &settings, &mut |p| reports.push(p)).unwrap();
        assert!(out.log_marginal_likelihood.is_finite());
        assert!(reports.iter().all(|p| p.starts == 2 && p.start < 2));
        assert_eq!(reports.last().map(|p| p.start), Some(1));
        // Evaluations count up within a start and restart at 1 in the next.
        assert_eq!(reports[0].evaluations, 1);
        for w in reports.windows(2) {
            let (a, b) = (w[0], w[1]);
            assert!(
                b.evaluations == a.evaluations + 1
                    || (b.start == a.start + 1 && b.evaluations == 1)
            );
        }
    }
}
