//! Short-horizon deck-motion prediction (issue 21, item 4).
//!
//! On a real sea the deck's motion is not periodic, so the tilt over the multirotor's
//! horizon (SPEC 7: 0.4 s by default; up to about 2 s) is predicted from the deck's recent
//! history. Each channel (roll β, pitch α, heave z) is one [`ArPredictor`]: an
//! autoregressive model of the mean-removed signal `y_t = x_t − μ`,
//!
//! ```text
//! y_t = φ_1 y_{t−1} + … + φ_p y_{t−p} + e_t,      e_t white, Var e_t = σ_e²,
//! ```
//!
//! fitted to a sliding window of the newest `N` samples (`μ` the window's mean) by
//! **Burg's method** (J. P. Burg, *Maximum entropy spectral analysis*, PhD thesis,
//! Stanford University, 1975; S. M. Kay and S. L. Marple, "Spectrum analysis — a modern
//! perspective", Proc. IEEE 69(11), 1981, sec. VI). Burg chooses the reflection
//! coefficients `k_m` one order at a time to minimise the sum of the forward and backward
//! prediction-error powers,
//!
//! ```text
//! k_m = −2 Σ_{n=m}^{N−1} f_{m−1}[n] b_{m−1}[n−1] / Σ_{n=m}^{N−1} (f_{m−1}[n]² + b_{m−1}[n−1]²),
//! f_m[n] = f_{m−1}[n] + k_m b_{m−1}[n−1],     b_m[n] = b_{m−1}[n−1] + k_m f_{m−1}[n],
//! a_m[i] = a_{m−1}[i] + k_m a_{m−1}[m−i],     a_m[m] = k_m,     φ_i = −a_p[i],
//! σ_m² = σ_{m−1}² (1 − k_m²),                 σ_0² = (1/N) Σ y_n²,
//! ```
//!
//! so `|k_m| ≤ 1` by Cauchy-Schwarz, and the fitted model is always stable (minimum phase)
//! and its innovation variance `σ_e² = σ_p²` never negative — the usual choice for short
//! ship-motion records, where Yule-Walker is biased and least squares may be unstable.
//!
//! **Forecast** (Box, Jenkins and Reinsel, *Time Series Analysis*, ch. 5): from the newest
//! `p` samples, `ŷ_{n+h} = Σ_i φ_i ŷ_{n+h−i}` with `ŷ_{n−j} = y_{n−j}` for the observed
//! past and future innovations set to zero; the mean is `μ + ŷ_{n+h}` and the forecast-error
//! variance is `σ_e² Σ_{j<h} ψ_j²`, with the MA(∞) weights `ψ_0 = 1`,
//! `ψ_j = Σ_{i=1}^{min(j,p)} φ_i ψ_{j−i}`. Step 0 is the newest sample itself (variance 0).
//! A time between samples, `s = k + w` steps with `0 < w < 1`, gets the linear
//! interpolation of the two neighbouring steps' means and of their variances; the latter is
//! an upper bound on the variance of the interpolated error, since
//! `Var((1−w) ε_k + w ε_{k+1}) ≤ ((1−w) σ_k + w σ_{k+1})² ≤ (1−w) σ_k² + w σ_{k+1}²`.
//!
//! **Before the first fit** (fewer than [`PredictorConfig::min_fit_secs`] of samples) the
//! forecast is the unconditional one: mean = the window's mean, variance = the window's
//! sample variance (divisor `n − 1`), marked [`ForecastModel::Unconditional`]. With fewer
//! than two samples there is no honest variance, and a forecast is
//! [`ForecastError::TooFewSamples`].
//!
//! **Sampling** ([`DeckPredictor::observe`]): samples must lie on the grid `dt_secs` after
//! the newest one, within `jitter_fraction · dt_secs`. A non-finite value or time, a time
//! not after the newest (late or duplicate) or off the grid is rejected with an
//! [`ObserveError`] and leaves every window unchanged. A gap of up to
//! [`PredictorConfig::max_gap_secs`] is resampled: the missing grid points are filled by
//! linear interpolation between the newest sample and the new one. A longer gap restarts
//! the windows from the new sample (the old model no longer describes "recent history").
//!
//! **Tilt.** The gate needs the squared tilt `φ_tilt²` (SPEC 5, rad²). For roll β and pitch
//! α the pad normal's tilt is exactly `φ_tilt = arccos(cos α cos β)`; the predictor uses the
//! small-angle form `φ_tilt² ≈ α² + β²`, whose expectation under the forecast is
//! `E[α² + β²] = μ_α² + σ_α² + μ_β² + σ_β²`. At α = β = 15° the exact value is 0.13550 rad²
//! (21.09°) and the approximation 0.13708 rad² (21.21°): 1.17 % high, i.e. conservative
//! for a gate (the error grows as the fourth power of the angles and is 0.3 % at 7.5°+7.5°).
//!
//! No allocation happens after construction: the window is a preallocated ring, the Burg
//! scratch and the `ψ` table are allocated once for the largest window and horizon, and a
//! forecast runs its recursion in a stack array of [`MAX_ORDER`] lags.

use std::collections::VecDeque;

use serde::{Deserialize, Serialize};
use thiserror::Error;

/// The largest AR order [`PredictorConfig::order`] accepts.
pub const MAX_ORDER: usize = 64;
/// The longest window [`PredictorConfig::window_secs`] accepts, s.
pub const MAX_WINDOW_SECS: f64 = 600.0;
/// The highest sampling rate [`PredictorConfig::sample_rate_hz`] accepts, Hz.
pub const MAX_SAMPLE_RATE_HZ: f64 = 1000.0;
/// The longest horizon [`PredictorConfig::max_horizon_secs`] accepts, s.
pub const MAX_HORIZON_SECS: f64 = 60.0;

/// The deck-motion predictor's settings (a `[predictor]`-style table; every field has a
/// default, unknown fields are an error).
///
/// Defaults: 10 Hz, a 30 s window (300 samples), order 16, a refit every 1 s, the first
/// fit after 10 s, forecasts up to 5 s ahead, gaps up to 0.5 s filled, ±25 % time jitter.
/// 10 Hz is the platform's tilt-measurement and MPC rate (SPEC 6-7): a 2 s tilt period is
/// 20 samples. 30 s holds about 15 periods of the prescribed wave (and several of a real
/// sea's 5-10 s ones) while a sea state changes over minutes. The order is chosen by the
/// narrow-band test of this module (`narrow_band_sea_one_second_forecast`): two slowly
/// dephasing sinusoids need p ≥ 4 in principle, and the 1 s forecast error falls until
/// p ≈ 12-16 and then flattens while the per-coefficient estimation noise grows with
/// `p / N`; 16 keeps `N / p` ≈ 19. A refit every 1 s matches the GP's online
/// re-conditioning (SPEC 6).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PredictorConfig {
    /// Sampling rate of the deck measurements, Hz; `dt_secs = 1 / sample_rate_hz`.
    /// Range (0, [`MAX_SAMPLE_RATE_HZ`]]. Default 10.
    pub sample_rate_hz: f64,
    /// Length of the sliding window the model is fitted to, s; the window holds
    /// `N = round(window_secs · sample_rate_hz)` samples. Range (0, [`MAX_WINDOW_SECS`]],
    /// and `2 · order < N`. Default 30.
    pub window_secs: f64,
    /// AR order `p`. Range 1..=[`MAX_ORDER`]. Default 16.
    pub order: usize,
    /// A refit every this long (rounded to whole samples, at least one), s. Range
    /// (0, `window_secs`]. Default 1.
    pub refit_every_secs: f64,
    /// The first fit once the window holds this much, s; until then forecasts are
    /// unconditional. Range (0, `window_secs`], and more than `2 · order` samples.
    /// Default 10.
    pub min_fit_secs: f64,
    /// The longest forecast, s (rounded up to whole samples). Range (0,
    /// [`MAX_HORIZON_SECS`]]. Default 5.
    pub max_horizon_secs: f64,
    /// Gaps up to this long are filled by linear interpolation; longer gaps restart the
    /// windows, s. Range [0, `window_secs`]. Default 0.5.
    pub max_gap_secs: f64,
    /// Tolerated deviation of a sample's time from the grid, as a fraction of `dt_secs`.
    /// Range [0, 0.5). Default 0.25.
    pub jitter_fraction: f64,
}

impl Default for PredictorConfig {
    fn default() -> Self {
        Self {
            sample_rate_hz: 10.0,
            window_secs: 30.0,
            order: 16,
            refit_every_secs: 1.0,
            min_fit_secs: 10.0,
            max_horizon_secs: 5.0,
            max_gap_secs: 0.5,
            jitter_fraction: 0.25,
        }
    }
}

/// A [`PredictorConfig`] field out of its range.
#[derive(Debug, Clone, PartialEq, Error)]
#[error("predictor config: `{field}` = {value} is out of range: {requirement}")]
pub struct PredictorConfigError {
    /// The field's name.
    pub field: &'static str,
    /// Its value (an order as a float).
    pub value: f64,
    /// What the field must satisfy.
    pub requirement: &'static str,
}

/// The sizes a valid configuration implies, in samples.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Sizes {
    dt_secs: f64,
    window: usize,
    order: usize,
    refit_every: usize,
    min_fit: usize,
    max_horizon: usize,
    max_gap: usize,
    jitter: f64,
}

fn require(
    ok: bool,
    field: &'static str,
    value: f64,
    requirement: &'static str,
) -> Result<(), PredictorConfigError> {
    if ok {
        Ok(())
    } else {
        Err(PredictorConfigError {
            field,
            value,
            requirement,
        })
    }
}

impl PredictorConfig {
    /// Checks every field against its range (see the fields) before anything is sized
    /// from them.
    ///
    /// # Errors
    /// The first field out of range, by name.
    pub fn validate(&self) -> Result<(), PredictorConfigError> {
        self.sizes().map(|_| ())
    }

    /// The sampling interval `1 / sample_rate_hz`, s (meaningful once valid).
    #[must_use]
    pub fn dt_secs(&self) -> f64 {
        1.0 / self.sample_rate_hz
    }

    fn sizes(&self) -> Result<Sizes, PredictorConfigError> {
        let rate = self.sample_rate_hz;
        require(
            rate.is_finite() && rate > 0.0 && rate <= MAX_SAMPLE_RATE_HZ,
            "sample_rate_hz",
            rate,
            "finite, in (0, 1000] Hz",
        )?;
        let w = self.window_secs;
        require(
            w.is_finite() && w > 0.0 && w <= MAX_WINDOW_SECS,
            "window_secs",
            w,
            "finite, in (0, 600] s",
        )?;
        let order = self.order;
        require(
            (1..=MAX_ORDER).contains(&order),
            "order",
            order as f64,
            "in 1..=64",
        )?;
        // Both bounded above, so the product is at most 6e5 and the cast exact.
        let window = (w * rate).round() as usize;
        require(
            2 * order < window,
            "order",
            order as f64,
            "2 · order < window samples (window_secs · sample_rate_hz)",
        )?;
        let fit = self.min_fit_secs;
        require(
            fit.is_finite() && fit > 0.0 && fit <= w,
            "min_fit_secs",
            fit,
            "finite, in (0, window_secs]",
        )?;
        let min_fit = ((fit * rate).round() as usize).min(window);
        require(
            min_fit > 2 * order,
            "min_fit_secs",
            fit,
            "more than 2 · order samples",
        )?;
        let refit = self.refit_every_secs;
        require(
            refit.is_finite() && refit > 0.0 && refit <= w,
            "refit_every_secs",
            refit,
            "finite, in (0, window_secs]",
        )?;
        let refit_every = ((refit * rate).round() as usize).max(1);
        let h = self.max_horizon_secs;
        require(
            h.is_finite() && h > 0.0 && h <= MAX_HORIZON_SECS,
            "max_horizon_secs",
            h,
            "finite, in (0, 60] s",
        )?;
        let max_horizon = ((h * rate - 1e-9).ceil() as usize).max(1);
        let gap = self.max_gap_secs;
        require(
            gap.is_finite() && (0.0..=w).contains(&gap),
            "max_gap_secs",
            gap,
            "finite, in [0, window_secs]",
        )?;
        let max_gap = (gap * rate + 1e-9).floor() as usize;
        let jitter = self.jitter_fraction;
        require(
            jitter.is_finite() && (0.0..0.5).contains(&jitter),
            "jitter_fraction",
            jitter,
            "finite, in [0, 0.5)",
        )?;
        Ok(Sizes {
            dt_secs: 1.0 / rate,
            window,
            order,
            refit_every,
            min_fit,
            max_horizon,
            max_gap,
            jitter,
        })
    }
}

/// Which model a [`Forecast`] came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ForecastModel {
    /// The fitted AR(p) model.
    Ar,
    /// No fit yet: the window's mean and sample variance.
    Unconditional,
}

/// A forecast of one channel at one future time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Forecast {
    /// The forecast mean `μ + ŷ_{n+s}` (the channel's unit).
    pub mean: f64,
    /// The forecast-error variance `σ_e² Σ_{j<s} ψ_j²` (the channel's unit, squared).
    pub variance: f64,
    /// The model behind it.
    pub model: ForecastModel,
}

impl Forecast {
    /// The forecast's standard deviation `√variance`.
    #[must_use]
    pub fn std_dev(&self) -> f64 {
        self.variance.max(0.0).sqrt()
    }
}

/// Why a forecast could not be made.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ForecastError {
    /// Too few samples in the window (a forecast needs 2, a fit `min_fit_secs` of them).
    #[error("too few samples: {have}, need {need}")]
    TooFewSamples {
        /// Samples in the window.
        have: usize,
        /// Samples needed.
        need: usize,
    },
    /// The horizon is negative or not a number, in steps.
    #[error("invalid horizon: {steps} steps")]
    InvalidHorizon {
        /// The requested horizon, steps of `dt_secs`.
        steps: f64,
    },
    /// The horizon is beyond `max_horizon_secs`.
    #[error("horizon {steps} steps is beyond the longest, {max_steps}")]
    HorizonTooLong {
        /// The requested horizon, steps of `dt_secs`.
        steps: f64,
        /// The longest horizon, steps.
        max_steps: usize,
    },
    /// The requested time is before the newest sample.
    #[error("time {t_secs} s is before the newest sample at {newest_secs} s")]
    BeforeNewest {
        /// The requested time, s.
        t_secs: f64,
        /// The newest sample's time, s.
        newest_secs: f64,
    },
}

/// Why a sample was rejected (every window is then unchanged).
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ObserveError {
    /// A value or the time is NaN or infinite.
    #[error("`{field}` is not finite: {value}")]
    NonFinite {
        /// The offending argument.
        field: &'static str,
        /// Its value.
        value: f64,
    },
    /// The time is not after the newest sample's (a late or duplicate sample).
    #[error("sample at {t_secs} s is not after the newest at {newest_secs} s")]
    NotAfterNewest {
        /// The sample's time, s.
        t_secs: f64,
        /// The newest sample's time, s.
        newest_secs: f64,
    },
    /// The time is off the sampling grid by more than `jitter_fraction · dt_secs`.
    #[error(
        "sample at {t_secs} s is {steps} steps after the newest at {newest_secs} s: off the grid"
    )]
    OffGrid {
        /// The sample's time, s.
        t_secs: f64,
        /// The newest sample's time, s.
        newest_secs: f64,
        /// `(t_secs − newest_secs) / dt_secs`.
        steps: f64,
    },
}

/// The fitted model, with its preallocated `ψ` and cumulative-variance tables.
#[derive(Debug, Clone)]
struct ArModel {
    /// The window's mean at the fit, μ.
    mean: f64,
    /// `φ_1..φ_p` in `phi[0..p]`, zero beyond.
    phi: [f64; MAX_ORDER],
    /// The innovation variance σ_e².
    sigma2: f64,
    /// `ψ_j`, j = 0..len.
    psi: Vec<f64>,
    /// `cum_var[h] = σ_e² Σ_{j<h} ψ_j²`, h = 0..len.
    cum_var: Vec<f64>,
}

/// One scalar channel: a sliding window of samples at a fixed `dt_secs` and the AR(p)
/// model fitted to it by Burg's method (see the module's doc for the math).
#[derive(Debug, Clone)]
pub struct ArPredictor {
    sizes: Sizes,
    window: VecDeque<f64>,
    since_fit: usize,
    fits: u64,
    fitted: bool,
    model: ArModel,
    forward: Vec<f64>,
    backward: Vec<f64>,
}

impl ArPredictor {
    /// An empty channel sized by `config` (all buffers allocated here, once).
    ///
    /// # Errors
    /// The configuration's first field out of range.
    pub fn new(config: &PredictorConfig) -> Result<Self, PredictorConfigError> {
        let sizes = config.sizes()?;
        // Steps up to max_horizon + 2 are read (the rate's central differences).
        let table = sizes.max_horizon + 3;
        Ok(Self {
            sizes,
            window: VecDeque::with_capacity(sizes.window),
            since_fit: 0,
            fits: 0,
            fitted: false,
            model: ArModel {
                mean: 0.0,
                phi: [0.0; MAX_ORDER],
                sigma2: 0.0,
                psi: vec![0.0; table],
                cum_var: vec![0.0; table],
            },
            forward: Vec::with_capacity(sizes.window),
            backward: Vec::with_capacity(sizes.window),
        })
    }

    /// Appends a sample (dropping the oldest once the window is full) and refits when the
    /// window holds `min_fit_secs` of samples and either no model exists yet or
    /// `refit_every_secs` of samples have arrived since the last fit. Returns whether it
    /// refitted.
    ///
    /// # Errors
    /// [`ObserveError::NonFinite`] for a NaN or infinite `x` (the window is unchanged).
    pub fn push(&mut self, x: f64) -> Result<bool, ObserveError> {
        if !x.is_finite() {
            return Err(ObserveError::NonFinite {
                field: "sample",
                value: x,
            });
        }
        if self.window.len() == self.sizes.window {
            self.window.pop_front();
        }
        self.window.push_back(x);
        self.since_fit += 1;
        if self.window.len() >= self.sizes.min_fit
            && (!self.fitted || self.since_fit >= self.sizes.refit_every)
        {
            self.fit();
            return Ok(true);
        }
        Ok(false)
    }

    /// Refits now, from the whole window.
    ///
    /// # Errors
    /// [`ForecastError::TooFewSamples`] while the window holds fewer than `min_fit_secs`
    /// of samples (the previous model, if any, is kept).
    pub fn refit(&mut self) -> Result<(), ForecastError> {
        if self.window.len() < self.sizes.min_fit {
            return Err(ForecastError::TooFewSamples {
                have: self.window.len(),
                need: self.sizes.min_fit,
            });
        }
        self.fit();
        Ok(())
    }

    /// Forgets every sample and the model.
    pub fn clear(&mut self) {
        self.window.clear();
        self.since_fit = 0;
        self.fitted = false;
    }

    fn fit(&mut self) {
        let n = self.window.len();
        let mean = self.window.iter().sum::<f64>() / n as f64;
        self.forward.clear();
        self.forward.extend(self.window.iter().map(|x| x - mean));
        self.backward.clear();
        self.backward.extend_from_slice(&self.forward);
        let model = &mut self.model;
        model.mean = mean;
        let e0 = self.forward.iter().map(|y| y * y).sum::<f64>() / n as f64;
        // A constant signal leaves only rounding residue after removing the mean: no
        // dynamics to fit (and none to divide by).
        let residue = 16.0 * f64::EPSILON * mean.abs();
        if e0 <= residue * residue {
            model.phi = [0.0; MAX_ORDER];
            model.sigma2 = e0;
        } else {
            model.sigma2 = burg(
                &mut self.forward,
                &mut self.backward,
                self.sizes.order,
                &mut model.phi,
                e0,
            );
        }
        let p = self.sizes.order;
        model.psi[0] = 1.0;
        model.cum_var[0] = 0.0;
        for j in 1..model.psi.len() {
            let mut s = 0.0;
            for i in 1..=j.min(p) {
                s += model.phi[i - 1] * model.psi[j - i];
            }
            model.psi[j] = s;
        }
        for h in 1..model.cum_var.len() {
            model.cum_var[h] = model.cum_var[h - 1] + model.sigma2 * model.psi[h - 1].powi(2);
        }
        self.fitted = true;
        self.since_fit = 0;
        self.fits += 1;
    }

    /// The forecast `h` whole steps (`h · dt_secs`) after the newest sample; step 0 is
    /// the newest sample itself, with variance 0.
    ///
    /// # Errors
    /// [`ForecastError::TooFewSamples`] with fewer than 2 samples;
    /// [`ForecastError::HorizonTooLong`] beyond `max_horizon_secs`.
    pub fn forecast(&self, h: usize) -> Result<Forecast, ForecastError> {
        self.forecast_steps(h as f64)
    }

    /// The forecast `steps` (fractional) sampling intervals after the newest sample: at
    /// `s = k + w`, the linear interpolation of steps `k` and `k + 1` in mean and in
    /// variance (an upper bound on the interpolated error's variance; module doc).
    ///
    /// # Errors
    /// As [`ArPredictor::forecast`], and [`ForecastError::InvalidHorizon`] for a negative
    /// or NaN `steps`.
    pub fn forecast_steps(&self, steps: f64) -> Result<Forecast, ForecastError> {
        let (k, w) = self.split(steps)?;
        let [m0, m1] = self.means::<2>(k as isize);
        let (v0, v1) = (self.variance_at(k), self.variance_at(k + 1));
        Ok(Forecast {
            mean: m0 + w * (m1 - m0),
            variance: v0 + w * (v1 - v0),
            model: self.model_kind(),
        })
    }

    /// The rate of change of the forecast mean `steps` intervals ahead, per second: the
    /// central differences `d_k = (m_{k+1} − m_{k−1}) / (2 dt)` of the step means `m_k`
    /// (observed samples for `k ≤ 0`), interpolated linearly between steps.
    ///
    /// # Errors
    /// As [`ArPredictor::forecast_steps`].
    pub fn mean_rate(&self, steps: f64) -> Result<f64, ForecastError> {
        let (k, w) = self.split(steps)?;
        let [mm, m0, m1, m2] = self.means::<4>(k as isize - 1);
        let two_dt = 2.0 * self.sizes.dt_secs;
        let d0 = (m1 - mm) / two_dt;
        let d1 = (m2 - m0) / two_dt;
        Ok(d0 + w * (d1 - d0))
    }

    fn split(&self, steps: f64) -> Result<(usize, f64), ForecastError> {
        if self.window.len() < 2 {
            return Err(ForecastError::TooFewSamples {
                have: self.window.len(),
                need: 2,
            });
        }
        if steps.is_nan() || steps < 0.0 {
            return Err(ForecastError::InvalidHorizon { steps });
        }
        if steps > self.sizes.max_horizon as f64 {
            return Err(ForecastError::HorizonTooLong {
                steps,
                max_steps: self.sizes.max_horizon,
            });
        }
        let k = steps.floor();
        Ok((k as usize, steps - k))
    }

    fn model_kind(&self) -> ForecastModel {
        if self.fitted {
            ForecastModel::Ar
        } else {
            ForecastModel::Unconditional
        }
    }

    fn variance_at(&self, k: usize) -> f64 {
        if k == 0 {
            0.0
        } else if self.fitted {
            self.model.cum_var[k]
        } else {
            self.window_variance().unwrap_or(0.0)
        }
    }

    /// The means at steps `first..first + M` (needs a non-empty window).
    fn means<const M: usize>(&self, first: isize) -> [f64; M] {
        let mut out = [0.0; M];
        let unconditional = if self.fitted {
            0.0
        } else {
            self.window_mean().unwrap_or(0.0)
        };
        if self.fitted {
            ar_mean_path(&self.model, self.sizes.order, &self.window, first, &mut out);
        } else {
            for (j, o) in out.iter_mut().enumerate() {
                let k = first + j as isize;
                *o = if k <= 0 {
                    observed(&self.window, k)
                } else {
                    unconditional
                };
            }
        }
        out
    }

    /// The fitted `φ_1..φ_p` (`y_t = Σ φ_i y_{t−i} + e_t`), or `None` before the first fit.
    #[must_use]
    pub fn coefficients(&self) -> Option<&[f64]> {
        self.fitted.then(|| &self.model.phi[..self.sizes.order])
    }

    /// The fitted innovation variance σ_e² (Burg's `σ_p²`), or `None` before the first fit.
    #[must_use]
    pub fn innovation_variance(&self) -> Option<f64> {
        self.fitted.then_some(self.model.sigma2)
    }

    /// The mean μ removed at the last fit, or `None` before the first fit.
    #[must_use]
    pub fn fitted_mean(&self) -> Option<f64> {
        self.fitted.then_some(self.model.mean)
    }

    /// The window's mean `(1/n) Σ x`, or `None` when empty.
    #[must_use]
    pub fn window_mean(&self) -> Option<f64> {
        let n = self.window.len();
        (n > 0).then(|| self.window.iter().sum::<f64>() / n as f64)
    }

    /// The window's sample variance `Σ (x − x̄)² / (n − 1)`, or `None` with fewer than two
    /// samples.
    #[must_use]
    pub fn window_variance(&self) -> Option<f64> {
        let n = self.window.len();
        if n < 2 {
            return None;
        }
        let mean = self.window.iter().sum::<f64>() / n as f64;
        Some(self.window.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64)
    }

    /// The window's mean square `(1/n) Σ x²` (population variance plus mean squared), or
    /// `None` when empty.
    #[must_use]
    pub fn window_mean_square(&self) -> Option<f64> {
        let n = self.window.len();
        (n > 0).then(|| self.window.iter().map(|x| x * x).sum::<f64>() / n as f64)
    }

    /// The newest sample, or `None` when empty.
    #[must_use]
    pub fn newest(&self) -> Option<f64> {
        self.window.back().copied()
    }

    /// The number of samples in the window.
    #[must_use]
    pub fn len(&self) -> usize {
        self.window.len()
    }

    /// Whether the window is empty.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.window.is_empty()
    }

    /// The window's capacity `N`, samples.
    #[must_use]
    pub fn capacity(&self) -> usize {
        self.sizes.window
    }

    /// The AR order `p`.
    #[must_use]
    pub fn order(&self) -> usize {
        self.sizes.order
    }

    /// The sampling interval, s.
    #[must_use]
    pub fn dt_secs(&self) -> f64 {
        self.sizes.dt_secs
    }

    /// The longest forecast, steps.
    #[must_use]
    pub fn max_horizon_steps(&self) -> usize {
        self.sizes.max_horizon
    }

    /// How many fits have been made since construction.
    #[must_use]
    pub fn fits(&self) -> u64 {
        self.fits
    }

    /// Samples pushed since the last fit (or since construction / [`ArPredictor::clear`]).
    #[must_use]
    pub fn samples_since_fit(&self) -> usize {
        self.since_fit
    }
}

/// The sample `k ≤ 0` steps from the newest (the oldest one beyond the window's start).
fn observed(window: &VecDeque<f64>, k: isize) -> f64 {
    let newest = window.len() as isize - 1;
    let idx = (newest + k).max(0) as usize;
    window.get(idx).copied().unwrap_or(0.0)
}

/// The AR mean forecast at steps `first..first + out.len()` from the window's newest `p`
/// samples: `ŷ_{n+k} = Σ φ_i ŷ_{n+k−i}`, future innovations zero, plus μ; observed samples
/// for `k ≤ 0`. Runs in a stack array of lags.
fn ar_mean_path(
    model: &ArModel,
    order: usize,
    window: &VecDeque<f64>,
    first: isize,
    out: &mut [f64],
) {
    let last = first + out.len() as isize - 1;
    for (j, o) in out.iter_mut().enumerate() {
        let k = first + j as isize;
        if k <= 0 {
            *o = observed(window, k);
        }
    }
    if last < 1 {
        return;
    }
    // lags[i] = ŷ_{current − i}: the newest p mean-removed samples, newest first (zero,
    // i.e. the mean, where the window is shorter than p).
    let mut lags = [0.0; MAX_ORDER];
    let n = window.len();
    for (i, lag) in lags.iter_mut().enumerate().take(order.min(n)) {
        *lag = window[n - 1 - i] - model.mean;
    }
    let phi = &model.phi[..order];
    for k in 1..=last {
        let y: f64 = phi.iter().zip(&lags[..order]).map(|(a, b)| a * b).sum();
        lags.copy_within(0..order - 1, 1);
        lags[0] = y;
        if k >= first {
            out[(k - first) as usize] = y + model.mean;
        }
    }
}

/// Burg's method on the mean-removed `f` (= `b` on entry; both overwritten), writing
/// `φ_1..φ_p` into `phi` and returning σ_p² (module doc). `e0 = (1/N) Σ y²`.
fn burg(f: &mut [f64], b: &mut [f64], order: usize, phi: &mut [f64; MAX_ORDER], e0: f64) -> f64 {
    let n = f.len();
    // a[0] = 1, x_t + Σ a_i x_{t−i} = e_t.
    let mut a = [0.0; MAX_ORDER + 1];
    let mut prev = [0.0; MAX_ORDER + 1];
    a[0] = 1.0;
    let mut e = e0;
    for m in 1..=order.min(n.saturating_sub(1)) {
        let mut num = 0.0;
        let mut den = 0.0;
        for i in m..n {
            num += f[i] * b[i - 1];
            den += f[i] * f[i] + b[i - 1] * b[i - 1];
        }
        if den.is_nan() || den <= 0.0 {
            // Every prediction error is zero: the model is exact already.
            break;
        }
        let k = (-2.0 * num / den).clamp(-1.0, 1.0);
        prev[..=m].copy_from_slice(&a[..=m]);
        for i in 1..m {
            a[i] = prev[i] + k * prev[m - i];
        }
        a[m] = k;
        // Downward, so that b[i − 1] is still the previous order's when it is read.
        for i in (m..n).rev() {
            let fi = f[i];
            let bi = b[i - 1];
            f[i] = fi + k * bi;
            b[i] = bi + k * fi;
        }
        e *= 1.0 - k * k;
    }
    phi.fill(0.0);
    for i in 1..=order {
        phi[i - 1] = -a[i];
    }
    e.max(0.0)
}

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
        if (steps - k).abs() > self.roll.sizes.jitter {
            return Err(ObserveError::OffGrid {
                t_secs,
                newest_secs,
                steps,
            });
        }
        let missing = k - 1.0;
        let outcome = if missing > self.roll.sizes.max_gap as f64 {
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
    /// after it), per channel, with the mean squared tilt and the heave rate.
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
        if steps < 0.0 {
            return Err(ForecastError::BeforeNewest {
                t_secs,
                newest_secs,
            });
        }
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
