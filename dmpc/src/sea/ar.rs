//! One channel of the deck-motion predictor: an autoregressive model fitted online by
//! Burg's method, and its forecasts.
//!
//! On a real sea the deck's motion is not periodic, so the tilt over the multirotor's
//! horizon (MODEL.md §5: 0.4 s by default; up to about 2 s) is predicted from the deck's recent
//! history. Each channel (roll β, pitch α, heave z) is one [`ArPredictor`]: an
//! autoregressive model of the mean-removed signal `y_t = x_t − μ`,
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
/// 0.07 rad, phases diffusing by 0.02 rad per sample, 0.5° measurement noise): the 1 s
/// forecast's rms error over the signal's std is 0.80 at p = 2, 0.46-0.48 for p = 4-12,
/// 0.23 at 16, **0.15 at 20**, 0.14 at 24, 0.13 at 32, 0.12 at 48 (the sum of two
/// narrow-band components is closer to an ARMA(4, 2) than to a low-order AR, and a long AR
/// approximates its MA part). 20 is the knee, the smallest order within a third of the best
/// swept (the test `the_default_order_is_the_knee_of_the_order_sweep` asserts it). Past 20
/// the gain is small while the cost of over-fitting a shorter process grows with `p / N`:
/// on an AR(2) process the default order's 1 s forecast-error variance is 9 % above the
/// true model's, order 2's 4 %.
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

    /// The tolerated deviation of a sample's time from the grid, in sampling intervals
    /// ([`PredictorConfig::jitter_fraction`]).
    pub(super) fn jitter_steps(&self) -> f64 {
        self.sizes.jitter
    }

    /// The longest gap filled by interpolation, in missing samples
    /// (`⌊max_gap_secs · sample_rate_hz⌋`).
    pub(super) fn max_gap_samples(&self) -> usize {
        self.sizes.max_gap
    }

    /// The window's samples, oldest first.
    #[cfg(test)]
    pub(super) fn samples(&self) -> &VecDeque<f64> {
        &self.window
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
#[cfg(test)]
pub(super) mod tests {
    use super::*;
    use crate::channel::standard_normal;
    use rand::SeedableRng;
    use rand::rngs::ChaCha8Rng;
    use std::f64::consts::PI;

    /// The default sampling interval, s.
    pub(in crate::sea) const DT: f64 = 0.1;

    /// The test AR(2) process's pole radius `r` and angle `θ` (a 0.3 Hz oscillation at
    /// 10 Hz): poles `r e^{±iθ}`.
    const AR2_R: f64 = 0.95;
    const AR2_THETA: f64 = 2.0 * PI * 0.3 * DT;

    /// The 0.3 Hz damped oscillation at 10 Hz: `a1 = 2 r cos θ`, `a2 = −r²`.
    pub(in crate::sea) fn ar2_true() -> [f64; 2] {
        [2.0 * AR2_R * AR2_THETA.cos(), -AR2_R * AR2_R]
    }

    /// `n` samples of `x_t = a1 x_{t−1} + a2 x_{t−2} + σ e_t` after a 2000-sample burn-in.
    pub(in crate::sea) fn ar2_series(a: [f64; 2], sigma: f64, n: usize, seed: u64) -> Vec<f64> {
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

    /// `Σ_{j<h} ψ_j²` of the AR(2) process with complex poles `r e^{±iθ}`
    /// (`φ = [2 r cos θ, −r²]`) from the closed form of its MA(∞) weights,
    /// `ψ_j = r^j sin((j + 1) θ) / sin θ` (the impulse response of a second-order difference
    /// equation; Box, Jenkins and Reinsel, sec. 3.2.4).
    fn ar2_psi_sq_sum(r: f64, theta: f64, h: usize) -> f64 {
        (0..h)
            .map(|j| {
                let psi = r.powi(j as i32) * ((j + 1) as f64 * theta).sin() / theta.sin();
                psi * psi
            })
            .sum()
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
            // The forecast variance of the fitted model against the closed form of its ψ_j
            // (its poles r e^{±iθ} from φ_1 = 2 r cos θ, φ_2 = −r²).
            let r = (-phi[1]).sqrt();
            let theta = (phi[0] / (2.0 * r)).acos();
            let fpe = pred.prediction_variance().unwrap();
            for h in [1, 2, 5, 10, 50] {
                let v = pred.forecast(h).unwrap().variance / fpe;
                let closed = ar2_psi_sq_sum(r, theta, h);
                assert!((v / closed - 1.0).abs() < 1e-12, "h = {h}: {v} vs {closed}");
            }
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
                let theory = sigma * sigma * ar2_psi_sq_sum(AR2_R, AR2_THETA, h);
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

    /// A pure sinusoid `x_n = A sin(ω n Δt + φ)` satisfies `x_n = 2 cos(ωΔt) x_{n−1} − x_{n−2}`
    /// exactly, so an AR(2) fit must find `φ = [2 cos ωΔt, −1]` with no innovation left, and
    /// its forecast is the sinusoid's continuation. The window holds whole periods (15 of
    /// 2 s), so its mean is zero and the mean-removed signal is the sinusoid itself.
    #[test]
    fn burg_on_a_pure_sinusoid_finds_its_recursion() {
        let omega_dt = 2.0 * PI * DT / 2.0;
        let cfg = PredictorConfig {
            order: 2,
            min_fit_secs: 30.0,
            refit_every_secs: 30.0,
            ..PredictorConfig::default()
        };
        for phase in [0.0, 0.7, 2.1] {
            let x = |n: usize| 0.1 * (omega_dt * n as f64 + phase).sin();
            let mut pred = ArPredictor::new(&cfg).unwrap();
            for n in 0..300 {
                pred.push(x(n)).unwrap();
            }
            assert_eq!(pred.fits(), 1);
            let phi = pred.coefficients().unwrap();
            let s2 = pred.innovation_variance().unwrap();
            let worst = (1..=50)
                .map(|h| (pred.forecast(h).unwrap().mean - x(299 + h)).abs())
                .fold(0.0, f64::max);
            println!(
                "phase {phase}: φ − [2 cos ωΔt, −1] = [{:.2e}, {:.2e}], σ_p² = {s2:.2e}, \
                 worst 5 s forecast error {worst:.2e} (amplitude 0.1)",
                phi[0] - 2.0 * omega_dt.cos(),
                phi[1] + 1.0
            );
            // Burg's frequency estimate of a finite record has a phase-dependent bias of
            // order 1/N (measured ≤ 6.0e-4 in φ_1 over these phases); φ_2 and the residual
            // are exact to ~1e-6. The forecast then drifts in phase by h δω, with
            // δω = |φ_1 − 2 cos ωΔt| / (2 sin ωΔt) (from 2 cos ω'Δt = φ_1), so its error
            // over 50 steps is at most A · 50 · δω (to first order; 10 % margin).
            let dphi1 = (phi[0] - 2.0 * omega_dt.cos()).abs();
            assert!(dphi1 < 1e-3, "{phi:?}");
            assert!((phi[1] + 1.0).abs() < 1e-5, "{phi:?}");
            let population = pred.window_variance().unwrap() * 299.0 / 300.0;
            assert!(s2 < 1e-6 * population, "{s2} vs {population}");
            let drift = 0.1 * 50.0 * dphi1 / (2.0 * omega_dt.sin());
            assert!(worst <= 1.1 * drift + 1e-9, "{worst} vs {drift}");
        }
    }

    /// A model of reflection coefficients `k_m` and innovation variance `σ_p²` has the
    /// stationary variance `σ_p² / Π (1 − k_m²)` (Levinson-Durbin), and Burg's
    /// `σ_p² = σ_0² Π (1 − k_m²)`: the fitted model's variance `σ_p² Σ_j ψ_j²` is the
    /// window's population variance `σ_0²` exactly. Far ahead the forecast variance is it
    /// times Akaike's factor `(N + p) / (N − p)`.
    #[test]
    fn the_fitted_model_s_variance_is_the_window_s() {
        // A fast-decaying AR(2) (poles 0.7 e^{±0.6i}); the forecast 60 s (600 steps) ahead
        // holds Σ ψ_j² but for a tail below 1e-15 even for the fitted order-20 model
        // (measured: the identity holds to 2e-15).
        let a = [2.0 * 0.7 * 0.6_f64.cos(), -0.49];
        let x = ar2_series(a, 0.05, 300, 17);
        for order in [2, 8, 20] {
            let cfg = PredictorConfig {
                max_horizon_secs: MAX_HORIZON_SECS,
                ..config(order, 30.0)
            };
            let mut pred = ArPredictor::new(&cfg).unwrap();
            for &v in &x {
                pred.push(v).unwrap();
            }
            let n = pred.len() as f64;
            let population = pred.window_variance().unwrap() * (n - 1.0) / n;
            let far = pred.forecast(pred.max_horizon_steps()).unwrap().variance;
            let s2 = pred.innovation_variance().unwrap();
            let fpe = pred.prediction_variance().unwrap();
            let p = order as f64;
            assert!((fpe / s2 - (n + p) / (n - p)).abs() < 1e-12);
            let model_variance = far * s2 / fpe;
            println!(
                "order {order}: model variance / window variance − 1 = {:.2e}",
                model_variance / population - 1.0
            );
            assert!(
                (model_variance / population - 1.0).abs() < 1e-9,
                "order {order}: {model_variance} vs {population}"
            );
        }
    }

    /// The default order is the knee of the order sweep on the narrow-band sea (0.5° noise,
    /// two seeds): the smallest swept order whose 1 s forecast error is within a third of
    /// the best swept order's. Measured (rms error / signal std, seeds 11 and 13): 0.80 at
    /// p = 2, 0.46-0.48 at 4-12, 0.23 at 16, 0.153 at 20, 0.14 at 24, 0.13 at 32, 0.12 at
    /// 48, so the default is 1.25-1.29× the best and order 16 1.9×.
    #[test]
    fn the_default_order_is_the_knee_of_the_order_sweep() {
        let orders = [2, 4, 8, 12, 16, 20, 24, 32, 48];
        for seed in [11, 13] {
            let noise = 0.5_f64.to_radians();
            let (clean, measured) =
                narrow_band(20_000, [2.0, 2.9], [0.12, 0.07], 0.02, noise, seed);
            let sd = std_of(&clean);
            let errors: Vec<f64> = orders
                .iter()
                .map(|&order| {
                    let cfg = PredictorConfig {
                        order,
                        ..PredictorConfig::default()
                    };
                    rms_error(&cfg, &measured, &clean, 10, None) / sd
                })
                .collect();
            let best = errors.iter().copied().fold(f64::INFINITY, f64::min);
            let knee = orders
                .iter()
                .zip(&errors)
                .find(|&(_, &e)| e <= 4.0 / 3.0 * best)
                .map(|(&order, _)| order);
            println!("seed {seed}: 1 s rms error / std by order {orders:?}: {errors:.3?}");
            assert_eq!(
                knee,
                Some(PredictorConfig::default().order),
                "seed {seed}: {errors:?}"
            );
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
    }
}
