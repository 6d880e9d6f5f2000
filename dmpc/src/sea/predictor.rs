//! Short-horizon deck-motion prediction (issue 21, item 4).
//!
//! On a real sea the deck's motion is not periodic, so the tilt over the multirotor's
//! horizon (MODEL.md §5: 0.4 s by default; up to about 2 s) is predicted from the deck's recent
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
//! `σ_e²` is Akaike's final prediction error `σ_p² (N + p) / (N − p)` (H. Akaike,
//! "Statistical predictor identification", Ann. Inst. Statist. Math. 22, 1970), not Burg's
//! residual `σ_p²` itself: the residual of a window is smaller than the innovation variance
//! by about `p / N`, and forecasting with estimated coefficients adds about another `p / N`
//! (at p = 20, N = 300 together 14 %; without it the 95 % interval of an AR(2) process
//! fitted at order 16 covered 91.5 % at 1 s instead of 95 %).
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
//! **Tilt.** The gate needs the squared tilt `φ_tilt²` (MODEL.md §3, rad²). For roll β and pitch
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
/// Defaults: 10 Hz, a 30 s window (300 samples), order 20, a refit every 1 s, the first
/// fit after 10 s, forecasts up to 5 s ahead, gaps up to 0.5 s filled, ±25 % time jitter.
/// 10 Hz is the platform's tilt-measurement and MPC rate (MODEL.md §4-5): a 2 s tilt period is
/// 20 samples. 30 s holds about 15 periods of the prescribed wave (and several of a real
/// sea's 5-10 s ones) while a sea state changes over minutes. The order comes from the
/// narrow-band sea of this module's tests (two sinusoids at 2 s and 2.9 s, 0.12 and
/// 0.07 rad, phases diffusing by 0.02 rad per sample, 0.5° measurement noise; the ignored
/// test `order_sweep` prints it): the 1 s forecast's rms error over the signal's std is
/// 0.80 at p = 2, 0.46-0.47 for p = 4-12, 0.23 at 16, **0.15 at 20**, 0.14 at 24, 0.13 at
/// 32 (the sum of two narrow-band components is closer to an ARMA(4, 2) than to a low-order
/// AR, and a long AR approximates its MA part). Past 20 the gain is small while the cost
/// of over-fitting a shorter process grows with `p / N`: on an AR(2) process the default
/// order's 1 s forecast-error variance is 9 % above the true model's, order 2's 4 %.
/// `N / p = 15`. A refit every 1 s matches the GP's online re-conditioning (MODEL.md §4).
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
    /// AR order `p`. Range 1..=[`MAX_ORDER`]. Default 20.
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
            order: 20,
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
    /// The forecast-error variance `σ_e² Σ_{j<s} ψ_j²` (the channel's unit, squared;
    /// `σ_e²` is [`ArPredictor::prediction_variance`]).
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
    /// Burg's innovation variance σ_p².
    sigma2: f64,
    /// The one-step prediction-error variance used by forecasts, Akaike's FPE
    /// `σ_e² = σ_p² (N + p) / (N − p)`.
    fpe: f64,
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
                fpe: 0.0,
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
        // n ≥ min_fit > 2p.
        model.fpe = model.sigma2 * (n + p) as f64 / (n - p) as f64;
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
            model.cum_var[h] = model.cum_var[h - 1] + model.fpe * model.psi[h - 1].powi(2);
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

    /// The fitted innovation variance (Burg's `σ_p²`, the mean squared forward/backward
    /// residual of the window), or `None` before the first fit.
    #[must_use]
    pub fn innovation_variance(&self) -> Option<f64> {
        self.fitted.then_some(self.model.sigma2)
    }

    /// The one-step forecast-error variance the forecasts use, Akaike's final prediction
    /// error `σ_e² = σ_p² (N + p) / (N − p)` (module doc), or `None` before the first fit.
    #[must_use]
    pub fn prediction_variance(&self) -> Option<f64> {
        self.fitted.then_some(self.model.fpe)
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
        if steps < -self.roll.sizes.jitter {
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
mod tests {
    use super::*;
    use crate::channel::standard_normal;
    use rand::SeedableRng;
    use rand::rngs::ChaCha8Rng;
    use std::f64::consts::PI;

    const DT: f64 = 0.1;

    /// The 0.3 Hz damped oscillation at 10 Hz: `a1 = 2 r cos ω`, `a2 = −r²`.
    fn ar2_true() -> [f64; 2] {
        let r: f64 = 0.95;
        let w = 2.0 * PI * 0.3 * DT;
        [2.0 * r * w.cos(), -r * r]
    }

    /// `n` samples of `x_t = a1 x_{t−1} + a2 x_{t−2} + σ e_t` after a 2000-sample burn-in.
    fn ar2_series(a: [f64; 2], sigma: f64, n: usize, seed: u64) -> Vec<f64> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let (mut x1, mut x2) = (0.0, 0.0);
        let mut out = Vec::with_capacity(n);
        for t in 0..n + 2000 {
            let x = a[0] * x1 + a[1] * x2 + sigma * standard_normal(&mut rng);
            x2 = x1;
            x1 = x;
            if t >= 2000 {
                out.push(x);
            }
        }
        out
    }

    /// `Σ_{j<h} ψ_j²` of the AR model `phi`, by the MA(∞) recursion written out directly.
    fn psi_sq_sum(phi: &[f64], h: usize) -> f64 {
        let mut psi = vec![1.0];
        for j in 1..h {
            let s = (1..=j.min(phi.len()))
                .map(|i| phi[i - 1] * psi[j - i])
                .sum();
            psi.push(s);
        }
        psi.iter().map(|p| p * p).sum()
    }

    /// A narrow-band "sea": two sinusoids (periods `periods_secs`, amplitudes `amps`) whose
    /// phases random-walk by `phase_sd` rad per sample; returns (clean, measured with
    /// `noise_sd` white noise).
    fn narrow_band(
        n: usize,
        periods_secs: [f64; 2],
        amps: [f64; 2],
        phase_sd: f64,
        noise_sd: f64,
        seed: u64,
    ) -> (Vec<f64>, Vec<f64>) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut phase = [0.3, 1.9];
        let mut clean = Vec::with_capacity(n);
        let mut measured = Vec::with_capacity(n);
        for t in 0..n {
            let time = t as f64 * DT;
            let mut x = 0.0;
            for c in 0..2 {
                phase[c] += phase_sd * standard_normal(&mut rng);
                x += amps[c] * (2.0 * PI * time / periods_secs[c] + phase[c]).sin();
            }
            clean.push(x);
            measured.push(x + noise_sd * standard_normal(&mut rng));
        }
        (clean, measured)
    }

    fn std_of(x: &[f64]) -> f64 {
        let m = x.iter().sum::<f64>() / x.len() as f64;
        (x.iter().map(|v| (v - m).powi(2)).sum::<f64>() / x.len() as f64).sqrt()
    }

    fn config(order: usize, window_secs: f64) -> PredictorConfig {
        PredictorConfig {
            order,
            window_secs,
            min_fit_secs: window_secs.min(10.0),
            ..PredictorConfig::default()
        }
    }

    /// RMS of the `h`-step error of `pred` fed `measured`, against `truth`, over origins
    /// every 5 samples once fitted; `model` optionally replaces the predictor's own.
    fn rms_error(
        cfg: &PredictorConfig,
        measured: &[f64],
        truth: &[f64],
        h: usize,
        model: Option<&ArModel>,
    ) -> f64 {
        let mut pred = ArPredictor::new(cfg).unwrap();
        let (mut sum, mut count) = (0.0, 0usize);
        for t in 0..measured.len() - h {
            pred.push(measured[t]).unwrap();
            if t < 300 || t % 5 != 0 || pred.coefficients().is_none() {
                continue;
            }
            let mean = match model {
                None => pred.forecast(h).unwrap().mean,
                Some(m) => {
                    let mut out = [0.0];
                    ar_mean_path(m, pred.order(), &pred.window, h as isize, &mut out);
                    out[0]
                }
            };
            sum += (truth[t + h] - mean).powi(2);
            count += 1;
        }
        (sum / count as f64).sqrt()
    }

    #[test]
    fn ar2_burg_fit_matches_true_coefficients() {
        let a = ar2_true();
        let sigma = 0.02;
        // 600 s at 10 Hz: one fit of the full window.
        let cfg = PredictorConfig {
            order: 2,
            window_secs: 600.0,
            min_fit_secs: 600.0,
            refit_every_secs: 600.0,
            ..PredictorConfig::default()
        };
        for seed in [1, 2, 3] {
            let x = ar2_series(a, sigma, 6000, seed);
            let mut pred = ArPredictor::new(&cfg).unwrap();
            for &v in &x {
                pred.push(v).unwrap();
            }
            assert_eq!(pred.len(), 6000);
            assert_eq!(pred.fits(), 1);
            let phi = pred.coefficients().unwrap();
            // Asymptotic standard error of either AR(2) coefficient: √((1 − a2²) / N)
            // (Box, Jenkins and Reinsel, sec. 7.2).
            let se = ((1.0 - a[1] * a[1]) / 6000.0).sqrt();
            let s2 = pred.innovation_variance().unwrap();
            println!(
                "seed {seed}: phi = [{:.5}, {:.5}] (true [{:.5}, {:.5}], se {se:.5}), \
                 sigma_e^2 / sigma^2 = {:.4}",
                phi[0],
                phi[1],
                a[0],
                a[1],
                s2 / (sigma * sigma)
            );
            for i in 0..2 {
                assert!((phi[i] - a[i]).abs() < 4.0 * se, "φ_{} = {}", i + 1, phi[i]);
            }
            assert!((s2 / (sigma * sigma) - 1.0).abs() < 0.10);
        }
    }

    #[test]
    fn ar2_forecast_error_variance_and_coverage() {
        let a = ar2_true();
        let sigma = 0.02;
        let x = ar2_series(a, sigma, 60_000, 7);
        for order in [2, PredictorConfig::default().order] {
            // The default window (30 s = 300 samples), refits every second.
            let cfg = config(order, 30.0);
            let mut pred = ArPredictor::new(&cfg).unwrap();
            let hs = [1usize, 5, 10];
            let mut sq = [0.0; 3];
            let mut covered = [0usize; 3];
            let mut count = 0usize;
            for t in 0..x.len() - 10 {
                pred.push(x[t]).unwrap();
                // Origins 10 samples apart: the 10-step errors share no innovations.
                if t < 300 || t % 10 != 0 {
                    continue;
                }
                count += 1;
                for (j, &h) in hs.iter().enumerate() {
                    let f = pred.forecast(h).unwrap();
                    assert_eq!(f.model, ForecastModel::Ar);
                    let e = x[t + h] - f.mean;
                    sq[j] += e * e;
                    if e.abs() <= 1.96 * f.std_dev() {
                        covered[j] += 1;
                    }
                }
            }
            for (j, &h) in hs.iter().enumerate() {
                let empirical = sq[j] / count as f64;
                let theory = sigma * sigma * psi_sq_sum(&a, h);
                let ratio = empirical / theory;
                let coverage = covered[j] as f64 / count as f64;
                println!(
                    "order {order}, h = {h}: empirical/theoretical variance = {ratio:.3}, \
                     95 % coverage = {:.1} % ({count} origins)",
                    100.0 * coverage
                );
                assert!((ratio - 1.0).abs() < 0.15, "h = {h}: ratio {ratio}");
                assert!((0.92..=0.98).contains(&coverage), "h = {h}: {coverage}");
            }
        }
    }

    #[test]
    fn narrow_band_sea_one_second_forecast() {
        // Tilt-like: 0.12 rad at 2 s (the prescribed wave's period) and 0.07 rad at 2.9 s,
        // phases diffusing by 0.02 rad per sample, measured with 0.5° noise (MODEL.md §4).
        let noise = 0.5_f64.to_radians();
        let (clean, measured) = narrow_band(20_000, [2.0, 2.9], [0.12, 0.07], 0.02, noise, 11);
        let sd = std_of(&clean);
        let cfg = PredictorConfig::default();
        let right = rms_error(&cfg, &measured, &clean, 10, None);
        // A model fitted to the same kind of sea at 1.25× the periods.
        let (_, other) = narrow_band(600, [2.5, 3.625], [0.12, 0.07], 0.02, noise, 12);
        let mut wrong = ArPredictor::new(&cfg).unwrap();
        for &v in &other[300..] {
            wrong.push(v).unwrap();
        }
        wrong.refit().unwrap();
        let wrong_err = rms_error(&cfg, &measured, &clean, 10, Some(&wrong.model));
        println!(
            "1 s forecast: rms error / signal std = {:.3} (right model), {:.3} (1.25× period)",
            right / sd,
            wrong_err / sd
        );
        assert!(right < 0.2 * sd, "{right} vs std {sd}");
        assert!(wrong_err > 0.5 * sd, "{wrong_err} vs std {sd}");
    }

    /// The order sweep behind the default order (run with `--ignored --nocapture`).
    #[test]
    #[ignore = "prints the order sweep that justifies the default order"]
    fn order_sweep() {
        for (noise_deg, seed) in [(0.5, 11), (0.5, 13), (0.0, 11)] {
            let noise = f64::to_radians(noise_deg);
            let (clean, measured) =
                narrow_band(20_000, [2.0, 2.9], [0.12, 0.07], 0.02, noise, seed);
            let sd = std_of(&clean);
            for order in [2, 4, 8, 12, 16, 20, 24, 32, 48] {
                let cfg = PredictorConfig {
                    order,
                    ..PredictorConfig::default()
                };
                let e: Vec<f64> = [4, 10, 20]
                    .iter()
                    .map(|&h| rms_error(&cfg, &measured, &clean, h, None) / sd)
                    .collect();
                println!(
                    "noise {noise_deg}°, seed {seed}, order {order:2}: rms/std at 0.4 s {:.3}, \
                     1 s {:.3}, 2 s {:.3}",
                    e[0], e[1], e[2]
                );
            }
        }
    }

    #[test]
    fn constant_signal_has_zero_variance_and_no_nan() {
        for c in [0.0, 0.05, -3.0] {
            let mut pred = ArPredictor::new(&PredictorConfig::default()).unwrap();
            for _ in 0..400 {
                pred.push(c).unwrap();
            }
            assert!(pred.fits() > 0);
            assert!(pred.coefficients().unwrap().iter().all(|v| v.is_finite()));
            let s2 = pred.innovation_variance().unwrap();
            assert!(s2.is_finite() && (0.0..1e-24).contains(&s2), "{s2}");
            for h in [0, 1, 10, 50] {
                let f = pred.forecast(h).unwrap();
                assert!((f.mean - c).abs() < 1e-12, "{f:?}");
                assert!(f.variance.is_finite() && f.variance < 1e-20, "{f:?}");
            }
            assert!(pred.mean_rate(3.5).unwrap().abs() < 1e-9);
        }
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
    fn too_few_samples_is_honest() {
        let cfg = PredictorConfig::default();
        let mut pred = ArPredictor::new(&cfg).unwrap();
        let too_few = |have| Err(ForecastError::TooFewSamples { have, need: 2 });
        assert_eq!(pred.forecast(1), too_few(0));
        assert_eq!(pred.window_variance(), None);
        pred.push(1.0).unwrap();
        assert_eq!(pred.forecast(1), too_few(1));
        for v in [2.0, 4.0, 5.0] {
            pred.push(v).unwrap();
        }
        // Mean 3, sample variance 10 / 3 (divisor n − 1).
        let f = pred.forecast(3).unwrap();
        assert_eq!(f.model, ForecastModel::Unconditional);
        assert!((f.mean - 3.0).abs() < 1e-12);
        assert!((f.variance - 10.0 / 3.0).abs() < 1e-12);
        // Step 0 is the newest sample.
        let f0 = pred.forecast(0).unwrap();
        assert!((f0.mean - 5.0).abs() < 1e-12 && f0.variance.abs() < 1e-15);
        assert_eq!(pred.coefficients(), None);
        assert_eq!(pred.innovation_variance(), None);
        assert_eq!(
            pred.refit(),
            Err(ForecastError::TooFewSamples { have: 4, need: 100 })
        );
        let deck = DeckPredictor::new(&cfg).unwrap();
        assert!(matches!(
            deck.predict(1.0),
            Err(ForecastError::TooFewSamples { have: 0, .. })
        ));
        assert!(deck.stationary_tilt_sq().is_err());
    }

    #[test]
    fn non_finite_input_is_rejected_and_changes_nothing() {
        let mut pred = ArPredictor::new(&PredictorConfig::default()).unwrap();
        pred.push(0.1).unwrap();
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            assert!(matches!(
                pred.push(bad),
                Err(ObserveError::NonFinite {
                    field: "sample",
                    ..
                })
            ));
        }
        assert_eq!(pred.len(), 1);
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
        pred.push(0.2).unwrap();
        assert!(matches!(
            pred.forecast_steps(-1.0),
            Err(ForecastError::InvalidHorizon { .. })
        ));
    }

    #[test]
    fn refit_timing() {
        // 10 Hz: the first fit at 100 samples (10 s), then every 10 samples (1 s).
        let mut pred = ArPredictor::new(&PredictorConfig::default()).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let mut refits = Vec::new();
        for i in 1..=130 {
            if pred.push(standard_normal(&mut rng)).unwrap() {
                refits.push(i);
            }
            assert_eq!(pred.coefficients().is_some(), i >= 100);
        }
        assert_eq!(refits, [100, 110, 120, 130]);
        assert_eq!(pred.fits(), 4);
        // On demand: a fit now, and the count to the next one starts again.
        for _ in 0..3 {
            pred.push(standard_normal(&mut rng)).unwrap();
        }
        pred.refit().unwrap();
        assert_eq!((pred.fits(), pred.samples_since_fit()), (5, 0));
        let next = (1..=10)
            .find(|_| pred.push(standard_normal(&mut rng)).unwrap())
            .unwrap();
        assert_eq!(next, 10);
        // The window slides at capacity.
        for _ in 0..400 {
            pred.push(standard_normal(&mut rng)).unwrap();
        }
        assert_eq!(pred.len(), 300);
        assert_eq!(pred.capacity(), 300);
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
        let w = &deck.roll().window;
        assert!((w[2] - 0.02).abs() < 1e-12 && (w[3] - 0.03).abs() < 1e-12);
        let p = &deck.pitch().window;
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
    fn forecast_between_samples_interpolates() {
        let x = ar2_series(ar2_true(), 0.02, 400, 3);
        let mut pred = ArPredictor::new(&PredictorConfig::default()).unwrap();
        for &v in &x {
            pred.push(v).unwrap();
        }
        let (f2, f3) = (pred.forecast(2).unwrap(), pred.forecast(3).unwrap());
        let f = pred.forecast_steps(2.25).unwrap();
        assert!((f.mean - (0.75 * f2.mean + 0.25 * f3.mean)).abs() < 1e-15);
        assert!((f.variance - (0.75 * f2.variance + 0.25 * f3.variance)).abs() < 1e-18);
        // The variance grows with the horizon and starts at σ_e².
        let s2 = pred.innovation_variance().unwrap();
        let fpe = pred.prediction_variance().unwrap();
        assert!((fpe / s2 - 320.0 / 280.0).abs() < 1e-12);
        assert!((pred.forecast(1).unwrap().variance - fpe).abs() < 1e-18);
        assert!(f3.variance > f2.variance);
    }

    #[test]
    fn deck_forecast_tilt_and_heave_rate() {
        // Roll and pitch from AR(2) processes, heave a 5 s sinusoid of 0.3 m.
        let a = ar2_true();
        let roll = ar2_series(a, 0.01, 400, 21);
        let pitch = ar2_series(a, 0.01, 400, 22);
        let omega = 2.0 * PI / 5.0;
        let mut deck = DeckPredictor::new(&PredictorConfig::default()).unwrap();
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
            let (r, p) = (f.roll_rad, f.pitch_rad);
            let tilt = r.mean * r.mean + r.variance + p.mean * p.mean + p.variance;
            assert!((f.tilt_sq_rad2 - tilt).abs() < 1e-15);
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
        // Far ahead the forecast tends to it (mean → μ, variance → the process variance).
        let far = deck.predict(t_newest + 5.0).unwrap();
        assert!((far.tilt_sq_rad2 / stationary - 1.0).abs() < 0.5);
    }

    #[test]
    fn small_angle_tilt_error_at_15_and_15_degrees() {
        let a = 15.0_f64.to_radians();
        let exact = (a.cos() * a.cos()).acos().powi(2);
        let approx = 2.0 * a * a;
        assert!((exact - 0.13550).abs() < 5e-6 && (approx - 0.13708).abs() < 5e-6);
        assert!(((approx / exact - 1.0) - 0.0117).abs() < 5e-4);
    }

    #[test]
    fn config_defaults_serde_and_bounds() {
        let cfg = PredictorConfig::default();
        cfg.validate().unwrap();
        assert!((cfg.dt_secs() - 0.1).abs() < 1e-15);
        let text = toml::to_string(&cfg).unwrap();
        assert_eq!(toml::from_str::<PredictorConfig>(&text).unwrap(), cfg);
        let partial: PredictorConfig = toml::from_str("order = 12").unwrap();
        assert_eq!(partial, PredictorConfig { order: 12, ..cfg });
        assert!(toml::from_str::<PredictorConfig>("ordre = 12").is_err());
        let field = |c: PredictorConfig| c.validate().unwrap_err().field;
        let d = PredictorConfig::default;
        assert_eq!(field(PredictorConfig { order: 0, ..d() }), "order");
        assert_eq!(field(PredictorConfig { order: 65, ..d() }), "order");
        // 2 · 20 ≥ 30 samples.
        let short = PredictorConfig {
            window_secs: 3.0,
            min_fit_secs: 3.0,
            ..d()
        };
        assert_eq!(field(short), "order");
        let rate = |sample_rate_hz| PredictorConfig {
            sample_rate_hz,
            ..d()
        };
        for bad in [0.0, -1.0, 1000.5, f64::NAN, f64::INFINITY] {
            assert_eq!(field(rate(bad)), "sample_rate_hz");
        }
        assert!(rate(1000.0).validate().is_ok());
        let window = |window_secs| PredictorConfig { window_secs, ..d() };
        assert_eq!(field(window(600.5)), "window_secs");
        assert_eq!(field(window(f64::NAN)), "window_secs");
        let min_fit = |min_fit_secs| PredictorConfig {
            min_fit_secs,
            ..d()
        };
        assert_eq!(field(min_fit(31.0)), "min_fit_secs");
        assert_eq!(field(min_fit(3.0)), "min_fit_secs");
        let refit = |refit_every_secs| PredictorConfig {
            refit_every_secs,
            ..d()
        };
        assert_eq!(field(refit(0.0)), "refit_every_secs");
        let horizon = |max_horizon_secs| PredictorConfig {
            max_horizon_secs,
            ..d()
        };
        assert_eq!(field(horizon(61.0)), "max_horizon_secs");
        let gap = |max_gap_secs| PredictorConfig {
            max_gap_secs,
            ..d()
        };
        assert_eq!(field(gap(-0.1)), "max_gap_secs");
        let jitter = |jitter_fraction| PredictorConfig {
            jitter_fraction,
            ..d()
        };
        assert_eq!(field(jitter(0.5)), "jitter_fraction");
        assert!(ArPredictor::new(&jitter(0.5)).is_err());
        assert!(DeckPredictor::new(&jitter(0.5)).is_err());
    }
}
