//! The deck-motion predictor: three [`ArPredictor`] channels (roll β, pitch α, heave z)
//! fed together on one sampling grid, and the deck's forecast built from them (the squared
//! tilt and the heave rate). The channels' model, its Burg fit and its forecast are in
//! [`super::ar`]; its types are re-exported here.
//!
//! **Sampling** ([`DeckPredictor::observe`]): samples must lie on the grid `dt_secs` after
//! the newest one, within `jitter_fraction · dt_secs`. A non-finite value or time, a time
//! not after the newest (late or duplicate) or off the grid is rejected with an
//! [`ObserveError`] and leaves every window unchanged. A gap of up to
//! [`PredictorConfig::max_gap_secs`] is resampled: the missing grid points are filled by
//! linear interpolation between the newest sample and the new one. A longer gap restarts
//! the windows from the new sample (the old model no longer describes "recent history").
//!
//! **Tilt.** The gate needs the squared tilt `φ_tilt²` (MODEL.md §3, rad²). For roll β and pitch
//! α the pad normal's tilt is exactly `φ_tilt = arccos(cos α cos β)`; the predictor uses the
//! small-angle form `φ_tilt² ≈ α² + β²`, whose expectation under the forecast is
//! `E[α² + β²] = μ_α² + σ_α² + μ_β² + σ_β²`. At α = β = 15° the exact value is 0.13550 rad²
//! (21.09°) and the approximation 0.13708 rad² (21.21°): 1.17 % high, i.e. conservative
//! for a gate. Expanding `cos φ_tilt = cos α cos β` to fourth order gives
//! `φ_tilt² = α² + β² − α² β² / 3 + O(angle⁶)`: the excess is `α² β² / 3` (0.29 % at
//! 7.5° + 7.5°), and zero when either angle is.

pub use super::ar::{
    ArPredictor, Forecast, ForecastError, ForecastModel, MAX_HORIZON_SECS, MAX_ORDER,
    MAX_SAMPLE_RATE_HZ, MAX_WINDOW_SECS, ObserveError, PredictorConfig, PredictorConfigError,
};

/// What [`DeckPredictor::observe`] did with an accepted sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Observed {
    /// Appended on the grid, one step after the newest.
    Appended,
    /// A gap of missing grid points was filled by linear interpolation, then appended.
    GapFilled {
        /// Grid points interpolated.
        interpolated: usize,
    },
    /// The gap was longer than `max_gap_secs`: the windows restarted from this sample.
    Restarted {
        /// The gap, s.
        gap_secs: f64,
    },
}

/// The deck's predicted motion at one future time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DeckForecast {
    /// The time forecast, s.
    pub t_secs: f64,
    /// How far after the newest sample, in sampling intervals.
    pub steps_ahead: f64,
    /// Roll β: mean (rad) and variance (rad²).
    pub roll_rad: Forecast,
    /// Pitch α: mean (rad) and variance (rad²).
    pub pitch_rad: Forecast,
    /// Heave z: mean (m) and variance (m²).
    pub heave_m: Forecast,
    /// The predicted mean squared tilt `E[φ_tilt²] ≈ μ_α² + σ_α² + μ_β² + σ_β²`, rad²
    /// (small angles; module doc for the error).
    pub tilt_sq_rad2: f64,
    /// The heave velocity's mean, d/dt of the heave forecast mean
    /// ([`ArPredictor::mean_rate`]), m/s.
    pub heave_rate_mps: f64,
}

/// Three [`ArPredictor`] channels — roll β, pitch α, heave z — fed together on one
/// sampling grid.
#[derive(Debug, Clone)]
pub struct DeckPredictor {
    roll: ArPredictor,
    pitch: ArPredictor,
    heave: ArPredictor,
    newest_secs: Option<f64>,
}

impl DeckPredictor {
    /// An empty predictor sized by `config`.
    ///
    /// # Errors
    /// The configuration's first field out of range.
    pub fn new(config: &PredictorConfig) -> Result<Self, PredictorConfigError> {
        let roll = ArPredictor::new(config)?;
        Ok(Self {
            pitch: roll.clone(),
            heave: roll.clone(),
            roll,
            newest_secs: None,
        })
    }

    /// Adds the deck's measurement at `t_secs`: roll β and pitch α in rad, heave in m.
    /// The time must be `k · dt_secs` after the newest sample's, within
    /// `jitter_fraction · dt_secs`, with `k ≥ 1`; `k − 1 ≤ max_gap_secs / dt_secs` missing
    /// points are filled by linear interpolation, a longer gap restarts the windows. The
    /// newest time becomes `t_secs` (jitter does not accumulate into rejections).
    ///
    /// # Errors
    /// [`ObserveError::NonFinite`], [`ObserveError::NotAfterNewest`] (late or duplicate),
    /// [`ObserveError::OffGrid`]; the windows are then unchanged.
    pub fn observe(
        &mut self,
        t_secs: f64,
        roll_rad: f64,
        pitch_rad: f64,
        heave_m: f64,
    ) -> Result<Observed, ObserveError> {
        for (field, value) in [
            ("t_secs", t_secs),
            ("roll_rad", roll_rad),
            ("pitch_rad", pitch_rad),
            ("heave_m", heave_m),
        ] {
            if !value.is_finite() {
                return Err(ObserveError::NonFinite { field, value });
            }
        }
        let sample = [roll_rad, pitch_rad, heave_m];
        let Some(newest_secs) = self.newest_secs else {
            self.push_all(sample);
            self.newest_secs = Some(t_secs);
            return Ok(Observed::Appended);
        };
        let dt = self.roll.dt_secs();
        let steps = (t_secs - newest_secs) / dt;
        let k = steps.round();
        if k < 1.0 {
            return Err(ObserveError::NotAfterNewest {
                t_secs,
                newest_secs,
            });
        }
        if (steps - k).abs() > self.roll.jitter_steps() {
            return Err(ObserveError::OffGrid {
                t_secs,
                newest_secs,
                steps,
            });
        }
        let missing = k - 1.0;
        let outcome = if missing > self.roll.max_gap_samples() as f64 {
            self.clear();
            Observed::Restarted {
                gap_secs: t_secs - newest_secs,
            }
        } else {
            // At most max_gap ≤ window samples, so the cast is exact.
            let missing = missing as usize;
            let from = [
                self.roll.newest().unwrap_or(roll_rad),
                self.pitch.newest().unwrap_or(pitch_rad),
                self.heave.newest().unwrap_or(heave_m),
            ];
            for j in 1..=missing {
                let w = j as f64 / k;
                self.push_all(std::array::from_fn(|c| from[c] + w * (sample[c] - from[c])));
            }
            if missing == 0 {
                Observed::Appended
            } else {
                Observed::GapFilled {
                    interpolated: missing,
                }
            }
        };
        self.push_all(sample);
        self.newest_secs = Some(t_secs);
        Ok(outcome)
    }

    fn push_all(&mut self, [roll, pitch, heave]: [f64; 3]) {
        // Finite by the checks in observe (and interpolation of finite values).
        let _ = self.roll.push(roll);
        let _ = self.pitch.push(pitch);
        let _ = self.heave.push(heave);
    }

    /// The forecast at `t_secs` (at or after the newest sample, at most `max_horizon_secs`
    /// after it), per channel, with the mean squared tilt and the heave rate. A time up to
    /// `jitter_fraction · dt_secs` before the newest sample is taken as the newest sample's
    /// (the same tolerance as [`DeckPredictor::observe`]'s grid).
    ///
    /// # Errors
    /// [`ForecastError::TooFewSamples`] with fewer than 2 samples,
    /// [`ForecastError::BeforeNewest`], [`ForecastError::InvalidHorizon`] (a NaN time),
    /// [`ForecastError::HorizonTooLong`].
    pub fn predict(&self, t_secs: f64) -> Result<DeckForecast, ForecastError> {
        let Some(newest_secs) = self.newest_secs else {
            return Err(ForecastError::TooFewSamples { have: 0, need: 2 });
        };
        let steps = (t_secs - newest_secs) / self.roll.dt_secs();
        if steps.is_nan() {
            return Err(ForecastError::InvalidHorizon { steps });
        }
        if steps < -self.roll.jitter_steps() {
            return Err(ForecastError::BeforeNewest {
                t_secs,
                newest_secs,
            });
        }
        // Within the sampling grid's tolerance of the newest sample: the newest sample.
        let steps = steps.max(0.0);
        let roll_rad = self.roll.forecast_steps(steps)?;
        let pitch_rad = self.pitch.forecast_steps(steps)?;
        let heave_m = self.heave.forecast_steps(steps)?;
        let heave_rate_mps = self.heave.mean_rate(steps)?;
        let tilt_sq_rad2 =
            pitch_rad.mean.powi(2) + pitch_rad.variance + roll_rad.mean.powi(2) + roll_rad.variance;
        Ok(DeckForecast {
            t_secs,
            steps_ahead: steps,
            roll_rad,
            pitch_rad,
            heave_m,
            tilt_sq_rad2,
            heave_rate_mps,
        })
    }

    /// The long-run mean squared tilt `E[α² + β²]` from the window: each channel's mean
    /// square `(1/n) Σ x²` (population variance plus mean squared), rad². A gate compares
    /// [`DeckForecast::tilt_sq_rad2`] against it.
    ///
    /// # Errors
    /// [`ForecastError::TooFewSamples`] when empty.
    pub fn stationary_tilt_sq(&self) -> Result<f64, ForecastError> {
        match (
            self.roll.window_mean_square(),
            self.pitch.window_mean_square(),
        ) {
            (Some(r), Some(p)) => Ok(r + p),
            _ => Err(ForecastError::TooFewSamples { have: 0, need: 1 }),
        }
    }

    /// Refits all three channels now.
    ///
    /// # Errors
    /// [`ForecastError::TooFewSamples`] before `min_fit_secs` of samples.
    pub fn refit(&mut self) -> Result<(), ForecastError> {
        self.roll.refit()?;
        self.pitch.refit()?;
        self.heave.refit()
    }

    /// Forgets every sample, the models and the newest time.
    pub fn clear(&mut self) {
        self.roll.clear();
        self.pitch.clear();
        self.heave.clear();
        self.newest_secs = None;
    }

    /// The newest sample's time, s, or `None` when empty.
    #[must_use]
    pub fn newest_secs(&self) -> Option<f64> {
        self.newest_secs
    }

    /// The roll β channel (rad).
    #[must_use]
    pub fn roll(&self) -> &ArPredictor {
        &self.roll
    }

    /// The pitch α channel (rad).
    #[must_use]
    pub fn pitch(&self) -> &ArPredictor {
        &self.pitch
    }

    /// The heave channel (m).
    #[must_use]
    pub fn heave(&self) -> &ArPredictor {
        &self.heave
    }
}

#[cfg(test)]
#[cfg(test)]
mod tests {
    use super::super::ar::tests::{DT, ar2_series, ar2_true};
    use super::*;
    use crate::models::TiltingPad;
    use std::f64::consts::PI;

    #[test]
    fn a_still_deck_forecasts_itself() {
        let mut deck = DeckPredictor::new(&PredictorConfig::default()).unwrap();
        for i in 0..400 {
            deck.observe(i as f64 * DT, 0.1, -0.2, 1.0).unwrap();
        }
        let f = deck.predict(40.0).unwrap();
        assert!((f.tilt_sq_rad2 - 0.05).abs() < 1e-12);
        assert!(f.heave_rate_mps.abs() < 1e-9);
        assert!((deck.stationary_tilt_sq().unwrap() - 0.05).abs() < 1e-12);
    }

    #[test]
    fn an_empty_deck_predicts_nothing() {
        let deck = DeckPredictor::new(&PredictorConfig::default()).unwrap();
        assert!(matches!(
            deck.predict(1.0),
            Err(ForecastError::TooFewSamples { have: 0, .. })
        ));
        assert!(deck.stationary_tilt_sq().is_err());
    }

    #[test]
    fn non_finite_input_is_rejected_and_changes_nothing() {
        let mut deck = DeckPredictor::new(&PredictorConfig::default()).unwrap();
        deck.observe(0.0, 0.0, 0.0, 0.0).unwrap();
        let err = deck.observe(0.1, 0.01, f64::NAN, 0.0).unwrap_err();
        assert!(matches!(
            err,
            ObserveError::NonFinite {
                field: "pitch_rad",
                ..
            }
        ));
        let err = deck.observe(f64::NAN, 0.01, 0.0, 0.0).unwrap_err();
        assert!(matches!(
            err,
            ObserveError::NonFinite {
                field: "t_secs",
                ..
            }
        ));
        assert_eq!(
            (deck.roll().len(), deck.pitch().len(), deck.heave().len()),
            (1, 1, 1)
        );
        assert_eq!(deck.newest_secs(), Some(0.0));
        assert!(matches!(
            deck.predict(f64::NAN),
            Err(ForecastError::InvalidHorizon { .. })
        ));
    }

    #[test]
    fn a_bad_config_is_refused() {
        let cfg = PredictorConfig {
            jitter_fraction: 0.5,
            ..PredictorConfig::default()
        };
        assert_eq!(
            DeckPredictor::new(&cfg).unwrap_err().field,
            "jitter_fraction"
        );
    }

    #[test]
    fn deck_sampling_rules() {
        let cfg = PredictorConfig::default();
        let mut deck = DeckPredictor::new(&cfg).unwrap();
        assert_eq!(deck.observe(5.0, 0.0, 0.0, 0.0), Ok(Observed::Appended));
        // Jitter within 25 % of dt is accepted, and the newest time is the stamp.
        assert_eq!(deck.observe(5.12, 0.01, 0.0, 0.0), Ok(Observed::Appended));
        assert_eq!(deck.newest_secs(), Some(5.12));
        // Duplicate and late samples.
        for t in [5.12, 5.0, 5.13] {
            assert!(matches!(
                deck.observe(t, 9.0, 9.0, 9.0),
                Err(ObserveError::NotAfterNewest { .. })
            ));
        }
        // Off the grid.
        assert!(matches!(
            deck.observe(5.27, 9.0, 9.0, 9.0),
            Err(ObserveError::OffGrid { .. })
        ));
        assert_eq!(deck.roll().len(), 2);
        assert_eq!(deck.newest_secs(), Some(5.12));
        // A gap of three intervals: two points interpolated.
        assert_eq!(
            deck.observe(5.42, 0.04, 0.3, -0.3),
            Ok(Observed::GapFilled { interpolated: 2 })
        );
        assert_eq!(deck.roll().len(), 5);
        let f = deck.roll().forecast(0).unwrap();
        assert!((f.mean - 0.04).abs() < 1e-12);
        let w = deck.roll().samples();
        assert!((w[2] - 0.02).abs() < 1e-12 && (w[3] - 0.03).abs() < 1e-12);
        let p = deck.pitch().samples();
        assert!((p[2] - 0.1).abs() < 1e-12 && (p[3] - 0.2).abs() < 1e-12);
        // Longer than 0.5 s: a restart.
        assert!(matches!(
            deck.observe(6.42, 0.0, 0.0, 0.0),
            Ok(Observed::Restarted { .. })
        ));
        assert_eq!(deck.heave().len(), 1);
        // Forecast times.
        deck.observe(6.52, 0.0, 0.1, 0.0).unwrap();
        assert!(matches!(
            deck.predict(6.49),
            Err(ForecastError::BeforeNewest { .. })
        ));
        // Within the grid's tolerance before the newest: the newest sample.
        let f = deck.predict(6.5).unwrap();
        assert!(f.steps_ahead.abs() < 1e-15 && (f.pitch_rad.mean - 0.1).abs() < 1e-15);
        assert!(matches!(
            deck.predict(6.52 + 5.01),
            Err(ForecastError::HorizonTooLong { max_steps: 50, .. })
        ));
        assert!(deck.predict(6.52 + 5.0).is_ok());
    }

    #[test]
    fn deck_forecast_tilt_and_heave_rate() {
        // Roll and pitch from AR(2) processes, heave a 5 s sinusoid of 0.3 m.
        let a = ar2_true();
        let roll = ar2_series(a, 0.01, 400, 21);
        let pitch = ar2_series(a, 0.01, 400, 22);
        let omega = 2.0 * PI / 5.0;
        let cfg = PredictorConfig {
            max_horizon_secs: MAX_HORIZON_SECS,
            ..PredictorConfig::default()
        };
        let mut deck = DeckPredictor::new(&cfg).unwrap();
        for i in 0..400 {
            let t = i as f64 * DT;
            deck.observe(t, roll[i], pitch[i], 0.3 * (omega * t).sin())
                .unwrap();
        }
        let t_newest = deck.newest_secs().unwrap();
        assert!((t_newest - 39.9).abs() < 1e-9);
        assert!(deck.predict(39.9 - 0.02).is_ok());
        for ahead in [0.0, 0.05, 0.3, 1.0] {
            let t = t_newest + ahead;
            let f = deck.predict(t).unwrap();
            if ahead == 0.0 {
                // The newest sample itself, known exactly.
                let newest = roll[399].powi(2) + pitch[399].powi(2);
                assert!((f.tilt_sq_rad2 - newest).abs() < 1e-15);
            }
            let rate = 0.3 * omega * (omega * t).cos();
            assert!(
                (f.heave_rate_mps - rate).abs() < 0.02 * 0.3 * omega,
                "{ahead}: {} vs {rate}",
                f.heave_rate_mps
            );
            assert!((f.heave_m.mean - 0.3 * (omega * t).sin()).abs() < 0.003);
        }
        // The long-run mean square: the window's Σ x² / n.
        let n = 300.0;
        let ms = |x: &[f64]| x[100..].iter().map(|v| v * v).sum::<f64>() / n;
        let stationary = deck.stationary_tilt_sq().unwrap();
        assert!((stationary - ms(&roll) - ms(&pitch)).abs() < 1e-15);
        // Far ahead the forecast mean is the fitted mean μ and the variance the fitted
        // model's stationary variance times Akaike's factor; Burg's model has the window's
        // population variance σ_0² (the channel's mean square less μ²), so
        // E[α² + β²] → Σ (μ² + σ_0² (N + p) / (N − p)), 2p / (N − p) = 40 / 280 of Σ σ_0²
        // above the stationary mean square.
        let far = deck.predict(t_newest + MAX_HORIZON_SECS).unwrap();
        let sigma0_sq: f64 = [deck.roll(), deck.pitch()]
            .iter()
            .map(|c| c.window_mean_square().unwrap() - c.fitted_mean().unwrap().powi(2))
            .sum();
        let limit = stationary + 40.0 / 280.0 * sigma0_sq;
        // Measured: within 1.5e-9 (the mean's and ψ's tails after 600 steps).
        println!(
            "MEASURE far/limit - 1 = {:.3e}, far/stationary = {:.5}",
            far.tilt_sq_rad2 / limit - 1.0,
            far.tilt_sq_rad2 / stationary
        );
        assert!(
            (far.tilt_sq_rad2 / limit - 1.0).abs() < 1e-6,
            "{} vs {limit}",
            far.tilt_sq_rad2
        );
    }

    /// The predictor's squared tilt is the small-angle `α² + β²`. The pad normal's exact
    /// tilt is `φ = arccos(cos α cos β)` ([`TiltingPad::tilt_rad`]); expanding
    /// `cos φ = cos α cos β` to fourth order gives `φ² = α² + β² − α² β² / 3 + O(angle⁶)`,
    /// so the approximation is high (conservative for a gate) by at least `α² β² / 3`; the
    /// sixth-order term adds about `(α² + β²) / 15` of that (measured: 0.9 % at 15° + 15°).
    /// On a still deck the forecast is the deck itself (variance 0), so the forecast's
    /// `tilt_sq_rad2` is the approximation at the deck's angles.
    #[test]
    fn small_angle_tilt_against_the_exact_tilt() {
        let tilt_sq_of_still_deck = |pitch_rad: f64, roll_rad: f64| {
            let mut deck = DeckPredictor::new(&PredictorConfig::default()).unwrap();
            for i in 0..200 {
                deck.observe(i as f64 * DT, roll_rad, pitch_rad, 0.0)
                    .unwrap();
            }
            deck.predict(19.9 + 1.0).unwrap().tilt_sq_rad2
        };
        let deg = f64::to_radians;
        for (a, b) in [
            (15.0, 15.0),
            (7.5, 7.5),
            (20.0, 5.0),
            (3.0, 12.0),
            (0.0, 10.0),
            (-10.0, 4.0),
        ] {
            let (a, b) = (deg(a), deg(b));
            let exact = (a.cos() * b.cos()).acos().powi(2);
            assert!((exact - TiltingPad::tilt_rad([a, b]).powi(2)).abs() < 1e-15);
            let excess = tilt_sq_of_still_deck(a, b) - exact;
            let fourth = a * a * b * b / 3.0;
            let sixth_bound = fourth * (a * a + b * b) / 10.0;
            assert!(
                excess >= fourth - 1e-15 && excess <= fourth + sixth_bound + 1e-15,
                "α {a}, β {b}: excess {excess}, fourth-order {fourth}"
            );
        }
        // The module doc's numbers: 0.13550 rad² exact, 0.13708 rad² approximated at
        // 15° + 15° (1.17 % high), 0.29 % high at 7.5° + 7.5°.
        let (a15, a7) = (deg(15.0), deg(7.5));
        let exact = (a15.cos() * a15.cos()).acos().powi(2);
        let approx = tilt_sq_of_still_deck(a15, a15);
        assert!((exact - 0.13550).abs() < 5e-6 && (approx - 0.13708).abs() < 5e-6);
        assert!((approx / exact - 1.0 - 0.01166).abs() < 1e-5);
        let exact7 = (a7.cos() * a7.cos()).acos().powi(2);
        assert!((tilt_sq_of_still_deck(a7, a7) / exact7 - 1.0 - 0.00287).abs() < 1e-5);
    }
}
