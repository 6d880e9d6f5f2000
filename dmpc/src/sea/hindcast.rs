//! The deck-motion predictor tried against the deck it forecasts (a hindcast): at each of
//! a few forecast origins the predictor has seen the deck's noisy measurements up to that
//! instant, as in a trial, and forecasts the next seconds; the truth is the deck itself.
//! For the sea report's figure and for checking that the forecast's uncertainty is honest
//! (the truth inside the ±2σ band about 95 % of the time).

use rand::SeedableRng;
use rand::rngs::ChaCha8Rng;

use super::deck::RaoCache;
use super::predictor::{DeckForecast, DeckPredictor, PredictorConfig};
use super::{Deck, DeckMotion, SeaError, VesselPose};

/// The most forecast origins a hindcast takes.
pub const MAX_ORIGINS: usize = 64;

/// Noise of the deck's measurements, as the trial's sensing has it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MeasurementNoise {
    /// Roll and pitch, rad (1σ).
    pub angle_rad: f64,
    /// Heave, m (1σ).
    pub heave_m: f64,
}

/// One origin's forecasts and the truth at the same times.
#[derive(Debug, Clone, PartialEq)]
pub struct HindcastRun {
    /// The forecast origin, s (the newest measurement's time).
    pub origin_secs: f64,
    /// The forecasts at `origin + k dt`, k = 1..=steps.
    pub forecasts: Vec<DeckForecast>,
    /// The deck at the same times.
    pub truth: Vec<DeckMotion>,
}

impl HindcastRun {
    /// The fraction of the forecast times at which each channel's truth lies within
    /// `z` standard deviations of the forecast mean: `[roll, pitch, heave]`.
    #[must_use]
    pub fn coverage(&self, z: f64) -> [f64; 3] {
        let n = self.forecasts.len().max(1) as f64;
        let mut inside = [0usize; 3];
        for (f, m) in self.forecasts.iter().zip(&self.truth) {
            for (k, (forecast, truth)) in [
                (&f.roll_rad, m.roll_rad),
                (&f.pitch_rad, m.pitch_rad),
                (&f.heave_m, m.heave_m),
            ]
            .into_iter()
            .enumerate()
            {
                if (truth - forecast.mean).abs() <= z * forecast.std_dev() {
                    inside[k] += 1;
                }
            }
        }
        inside.map(|i| i as f64 / n)
    }
}

/// [`HindcastRun::coverage`] averaged over `runs` (each run weighs the same).
#[must_use]
pub fn mean_coverage(runs: &[HindcastRun], z: f64) -> [f64; 3] {
    let n = runs.len().max(1) as f64;
    runs.iter().fold([0.0; 3], |mut acc, r| {
        for (a, c) in acc.iter_mut().zip(r.coverage(z)) {
            *a += c / n;
        }
        acc
    })
}

/// `√(mean of f(run, k)²)` over every run and every forecast step `k` in `leads` (pooled):
/// an rms error when `f` is forecast minus truth, the deck's rms when `f` is the truth.
/// Steps past a run's end are skipped.
#[must_use]
pub fn pooled_rms(
    runs: &[HindcastRun],
    leads: std::ops::Range<usize>,
    f: impl Fn(&HindcastRun, usize) -> f64,
) -> f64 {
    let (mut sum, mut n) = (0.0, 0usize);
    for r in runs {
        for k in leads.clone().filter(|&k| k < r.forecasts.len()) {
            sum += f(r, k).powi(2);
            n += 1;
        }
    }
    (sum / n.max(1) as f64).sqrt()
}

/// Forecasts of `deck` (the vessel at `pose`) from each time of `origins_secs`, over
/// `horizon_secs`: before each origin the predictor takes the measurements of the
/// `config.window_secs` before it on its grid, with `noise` drawn from `seed`, and is
/// refitted at the origin. The times are the deck's own clock.
///
/// # Errors
/// [`SeaError::Invalid`] for more than [`MAX_ORIGINS`] origins, a non-finite origin, a
/// horizon not in `(0, config.max_horizon_secs]`, a negative or non-finite noise, or a
/// predictor that cannot be built or fitted (naming why).
pub fn hindcast(
    deck: &Deck,
    pose: &VesselPose,
    config: &PredictorConfig,
    noise: MeasurementNoise,
    origins_secs: &[f64],
    horizon_secs: f64,
    seed: u64,
) -> Result<Vec<HindcastRun>, SeaError> {
    let invalid = |why: String| SeaError::Invalid(format!("hindcast: {why}"));
    if origins_secs.len() > MAX_ORIGINS {
        return Err(invalid(format!(
            "{} origins, at most {MAX_ORIGINS}",
            origins_secs.len()
        )));
    }
    if !(horizon_secs > 0.0 && horizon_secs <= config.max_horizon_secs) {
        return Err(invalid(format!(
            "horizon {horizon_secs} s: must be in (0, {}] s (sea.predictor.max_horizon_secs)",
            config.max_horizon_secs
        )));
    }
    if !(noise.angle_rad >= 0.0
        && noise.angle_rad.is_finite()
        && noise.heave_m >= 0.0
        && noise.heave_m.is_finite())
    {
        return Err(invalid(format!("noise {noise:?}: must be finite and ≥ 0")));
    }
    let dt = config.dt_secs();
    let measured = (config.window_secs / dt).ceil() as usize + 1;
    let steps = (horizon_secs / dt).floor() as usize;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    // The pose is fixed: its RAOs are computed once.
    let mut cache = RaoCache::default();
    let mut runs = Vec::with_capacity(origins_secs.len());
    for &origin in origins_secs {
        if !origin.is_finite() {
            return Err(invalid(format!("origin {origin}: not finite")));
        }
        let mut predictor =
            DeckPredictor::new(config).map_err(|e| invalid(format!("the predictor: {e}")))?;
        for j in (0..measured).rev() {
            let t = origin - dt * j as f64;
            let m = deck.motion_cached(&mut cache, pose, t);
            predictor
                .observe(
                    t,
                    m.roll_rad + noise.angle_rad * crate::channel::standard_normal(&mut rng),
                    m.pitch_rad + noise.angle_rad * crate::channel::standard_normal(&mut rng),
                    m.heave_m + noise.heave_m * crate::channel::standard_normal(&mut rng),
                )
                .map_err(|e| invalid(format!("a measurement at {t} s: {e}")))?;
        }
        predictor
            .refit()
            .map_err(|e| invalid(format!("fitting at {origin} s: {e}")))?;
        let mut forecasts = Vec::with_capacity(steps);
        let mut truth = Vec::with_capacity(steps);
        for k in 1..=steps {
            let t = origin + dt * k as f64;
            forecasts.push(
                predictor
                    .predict(t)
                    .map_err(|e| invalid(format!("forecasting {t} s: {e}")))?,
            );
            truth.push(deck.motion_cached(&mut cache, pose, t));
        }
        runs.push(HindcastRun {
            origin_secs: origin,
            forecasts,
            truth,
        });
    }
    Ok(runs)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;
    use crate::sea::SeaConfig;

    /// On the sea experiment's roughest sea, the predictor's ±2σ band holds the truth
    /// about as often as it claims (95 %), and its forecast half a second ahead beats the
    /// deck's own spread (it is worth more than the long-run mean).
    #[test]
    fn the_forecast_band_holds_the_truth_as_often_as_it_says() {
        let mut sea = SeaConfig::default();
        sea.state.significant_height_m = 0.3;
        let deck = Deck::build(&sea, 11).unwrap();
        let pose = VesselPose::at_rest([0.0, 0.0, 0.3]);
        let noise = MeasurementNoise {
            angle_rad: 0.5f64.to_radians(),
            heave_m: 0.005,
        };
        let origins: Vec<f64> = (0..40).map(|k| 100.0 + 7.3 * k as f64).collect();
        let runs = hindcast(&deck, &pose, &sea.predictor, noise, &origins, 2.0, 3).unwrap();
        assert!(runs.iter().all(|r| r.forecasts.len() == 20));
        let cover = mean_coverage(&runs, 2.0);
        for (k, c) in cover.iter().enumerate() {
            assert!((0.88..=0.99).contains(c), "channel {k}: coverage {c}");
        }
        // Half a second ahead and less, the forecast is worth much more than the deck's
        // long-run mean (its error against the deck's rms, pooled over origins and leads);
        // and its claimed spread grows with the lead.
        let pooled = |f: &dyn Fn(&HindcastRun, usize) -> f64| pooled_rms(&runs, 0..5, f);
        let err = pooled(&|r, k| r.forecasts[k].pitch_rad.mean - r.truth[k].pitch_rad);
        let spread = pooled(&|r, k| r.truth[k].pitch_rad);
        assert!(
            err < 0.6 * spread,
            "pitch ≤ 0.5 s ahead: rms error {err} vs {spread}"
        );
        let herr = pooled(&|r, k| r.forecasts[k].heave_m.mean - r.truth[k].heave_m);
        let hspread = pooled(&|r, k| r.truth[k].heave_m);
        assert!(
            herr < 0.5 * hspread,
            "heave ≤ 0.5 s ahead: rms error {herr} vs {hspread}"
        );
        let f = &runs[0].forecasts;
        assert!(f[19].pitch_rad.variance > 2.0 * f[0].pitch_rad.variance);
        println!(
            "coverage {cover:?}; ≤ 0.5 s ahead: pitch {err:.4} of {spread:.4} rad, heave {herr:.4} of {hspread:.4} m"
        );
    }

    #[test]
    fn bad_hindcasts_name_the_cause() {
        let sea = SeaConfig::default();
        let deck = Deck::build(&sea, 1).unwrap();
        let pose = VesselPose::at_rest([0.0, 0.0, 0.0]);
        let noise = MeasurementNoise {
            angle_rad: 0.0,
            heave_m: 0.0,
        };
        let e = |origins: &[f64], h: f64, n: MeasurementNoise| {
            hindcast(&deck, &pose, &sea.predictor, n, origins, h, 0)
                .unwrap_err()
                .to_string()
        };
        assert!(e(&[0.0; 65], 1.0, noise).contains("at most 64"));
        assert!(e(&[0.0], 0.0, noise).contains("horizon 0 s"));
        assert!(e(&[0.0], 99.0, noise).contains("max_horizon_secs"));
        assert!(e(&[f64::NAN], 1.0, noise).contains("origin NaN"));
        let bad = MeasurementNoise {
            angle_rad: f64::NAN,
            heave_m: 0.0,
        };
        assert!(e(&[0.0], 1.0, bad).contains("noise"));
    }
}
