//! Tilt maps of a deck at sea, behind [`crate::tilt::TiltMap`], so the
//! landing gate and the multirotor's tilt cost use them as they use the paper's maps:
//!
//! - [`DeckOracle`]: the deck's future known exactly (no real system has it: the upper
//!   bound of what timing can do);
//! - [`DeckForecastMap`]: the deck's tilt forecast from its recent history (the
//!   predictor's mean and variance over the commit-to-contact window);
//! - [`sample_deck`]: the data the paper's method learns its periodic GP from, the deck's
//!   tilt measured over the minute before the trial (the GP itself is [`crate::tilt::GpMap`]).
//!
//! On a rigid deck the tilt is the same wherever on the deck one lands, and a homogeneous
//! sea has the same statistics wherever the vessel is, so these maps do not depend on the
//! query position `q`: their gradients and Hessians in `q` are exactly zero (see
//! `docs/DECISIONS.md`). A map's time is the trial's wave clock.

use std::cell::{Cell, RefCell};

use gp::{Dataset, GpError};
use rand::SeedableRng;
use rand::rngs::ChaCha8Rng;

use super::SeaError;
use super::deck::{Deck, RaoCache};
use super::predictor::{
    ArPredictor, DeckForecast, DeckPredictor, Forecast, ForecastError, Observed, PredictorConfig,
};
use super::vessel::VesselPose;
use crate::channel::standard_normal;
use crate::models::TiltingPad;
use crate::tilt::{MapValue, TiltMap};

/// The deck's tilt `φ_tilt²(t)` (rad²) at the vessel's current pose, known exactly at every
/// future time.
#[derive(Debug)]
pub struct DeckOracle {
    deck: Deck,
    pose: Cell<VesselPose>,
    heave_rate_weight: f64,
    period_secs: f64,
    rao_cache: RefCell<RaoCache>,
}

impl DeckOracle {
    /// The oracle of `deck`, the vessel at `pose`, the heave rate weighted by
    /// `heave_rate_weight` (rad² per (m/s)²); `period_secs` is the period its
    /// `period_mean` is said to span (the sea's peak period).
    #[must_use]
    pub fn new(deck: Deck, pose: VesselPose, heave_rate_weight: f64, period_secs: f64) -> Self {
        Self {
            deck,
            pose: Cell::new(pose),
            heave_rate_weight,
            period_secs,
            rao_cache: RefCell::new(RaoCache::default()),
        }
    }

    /// The deck's motion at `t_wave` at the current pose (its RAOs cached as the world's
    /// are, [`Deck::motion_cached`]).
    fn motion(&self, t_wave: f64) -> crate::sea::DeckMotion {
        self.deck
            .motion_cached(&mut self.rao_cache.borrow_mut(), &self.pose.get(), t_wave)
    }

    /// The vessel's pose now (the world tells it every step).
    pub fn set_pose(&self, pose: VesselPose) {
        self.pose.set(pose);
    }
}

impl TiltMap for DeckOracle {
    /// The deck's quiescence index `φ_tilt² + c_z max(ż, 0)²` at `t_wave` (`φ_tilt =
    /// arccos(cos α cos β)`, `ż` the heave rate at the pad: only a rising deck adds to the
    /// touchdown speed), gradient and Hessian zero.
    fn eval(&self, _q: [f64; 2], t_wave: f64) -> MapValue {
        let m = self.motion(t_wave);
        MapValue {
            value: TiltingPad::tilt_rad(m.attitude()).powi(2)
                + self.heave_rate_weight * m.heave_rate_m_s.max(0.0).powi(2),
            ..MapValue::default()
        }
    }

    fn tilt_sq(&self, _q: [f64; 2], t_wave: f64) -> f64 {
        let m = self.motion(t_wave);
        TiltingPad::tilt_rad(m.attitude()).powi(2)
    }

    fn prices_more_than_tilt(&self) -> bool {
        self.heave_rate_weight > 0.0
    }

    fn period_secs(&self) -> f64 {
        self.period_secs
    }

    /// The long-run mean of the index at the current pose ([`Deck::mean_tilt_sq`] plus
    /// `c_z/2` [`Deck::mean_heave_rate_sq`]: a zero-mean rate rises half the time), which sets the gate's opening threshold
    /// `φ_open = ρ_open √(mean)`.
    fn period_mean(&self, _q: [f64; 2], _n: usize) -> MapValue {
        MapValue {
            value: self
                .deck
                .mean_index(&self.pose.get(), self.heave_rate_weight),
            ..MapValue::default()
        }
    }
}

/// The deck's motion forecast from its own recent history ([`DeckPredictor`], and one
/// more AR channel for the heave rate the deck's inertial sensor measures): `f_w(t)` is
/// the predicted quiescence index
///
/// ```text
/// f_w(t) = E[φ_tilt²(t)] + c_z E[max(ż(t), 0)²]
///        = μ_α² + σ_α² + μ_β² + σ_β² + c_z ((μ² + σ²) Φ(μ/σ) + μ σ φ(μ/σ))_ż   [rad²]
/// ```
///
/// (the heave rate's forecast taken as Gaussian, `N(μ_ż, σ_ż²)`; only a rising deck adds
/// to the touchdown speed, a falling one takes from it)
///
/// so the forecast's uncertainty counts as motion (a gate that opens on it opens only
/// where the predictor is sure the deck will be quiet), and `c_z` ([`SeaConfig`]'s
/// `heave_rate_weight`) prices the deck's heave rate in the tilt's units. A time the
/// predictor cannot forecast (too few samples, beyond its horizon) is NaN: the gate takes
/// that as no evidence.
///
/// [`SeaConfig`]: super::SeaConfig
#[derive(Debug)]
pub struct DeckForecastMap {
    predictor: RefCell<DeckPredictor>,
    heave_rate: RefCell<ArPredictor>,
    heave_rate_weight: f64,
    period_secs: f64,
    next_sample_secs: Cell<f64>,
    dt_secs: f64,
}

impl DeckForecastMap {
    /// An empty predictor of `config`, the heave rate weighted by `heave_rate_weight`
    /// (rad² per (m/s)²); `period_secs` is the period its `period_mean` is said to span
    /// (the sea's peak period).
    ///
    /// # Errors
    /// [`SeaError::Invalid`] for a bad predictor configuration.
    pub fn new(
        config: &PredictorConfig,
        heave_rate_weight: f64,
        period_secs: f64,
    ) -> Result<Self, SeaError> {
        let bad = |e: super::predictor::PredictorConfigError| SeaError::Invalid(format!("sea.{e}"));
        let predictor = DeckPredictor::new(config).map_err(bad)?;
        let heave_rate = ArPredictor::new(config).map_err(bad)?;
        Ok(Self {
            predictor: RefCell::new(predictor),
            heave_rate: RefCell::new(heave_rate),
            heave_rate_weight,
            period_secs,
            next_sample_secs: Cell::new(f64::NEG_INFINITY),
            dt_secs: config.dt_secs(),
        })
    }

    /// Whether a measurement is due at wave-clock time `t_wave` (one every `1/rate`).
    #[must_use]
    pub fn is_due(&self, t_wave: f64) -> bool {
        t_wave >= self.next_sample_secs.get() - 1e-9
    }

    /// Adds the deck's measured roll, pitch (rad), heave (m) and heave rate (m/s) at the
    /// sampling time due (the grid time, at most one simulator step before `t_wave`). A
    /// rejected sample is dropped: the predictor's windows stay as they were.
    pub fn observe(&self, t_wave: f64, [roll_rad, pitch_rad, heave_m, heave_rate_m_s]: [f64; 4]) {
        let due = self.next_sample_secs.get();
        let t = if due.is_finite() { due } else { t_wave };
        let observed = self
            .predictor
            .borrow_mut()
            .observe(t, roll_rad, pitch_rad, heave_m);
        let mut rate = self.heave_rate.borrow_mut();
        match observed {
            Ok(Observed::Appended) => {
                let _ = rate.push(heave_rate_m_s);
            }
            Ok(Observed::GapFilled { interpolated }) => {
                // As the predictor's channels: linearly from the last rate over the gap.
                let last = rate.newest().unwrap_or(heave_rate_m_s);
                let k = (interpolated + 1) as f64;
                for j in 1..=interpolated {
                    let _ = rate.push(last + (heave_rate_m_s - last) * j as f64 / k);
                }
                let _ = rate.push(heave_rate_m_s);
            }
            Ok(Observed::Restarted { .. }) => {
                rate.clear();
                let _ = rate.push(heave_rate_m_s);
            }
            Err(_) => {}
        }
        if let Some(newest) = self.predictor.borrow().newest_secs() {
            self.next_sample_secs.set(newest + self.dt_secs);
        }
    }

    /// The forecast at `t_wave` (tilt, heave, the heave rate's mean).
    ///
    /// # Errors
    /// The predictor's [`ForecastError`].
    pub fn forecast(&self, t_wave: f64) -> Result<DeckForecast, ForecastError> {
        self.predictor.borrow().predict(t_wave)
    }

    /// The heave rate's forecast at `t_wave` (mean m/s, variance (m/s)²).
    ///
    /// # Errors
    /// The predictor's [`ForecastError`].
    pub fn heave_rate_forecast(&self, t_wave: f64) -> Result<Forecast, ForecastError> {
        let newest = self
            .predictor
            .borrow()
            .newest_secs()
            .ok_or(ForecastError::TooFewSamples { have: 0, need: 2 })?;
        let steps = ((t_wave - newest) / self.dt_secs).max(0.0);
        self.heave_rate.borrow().forecast_steps(steps)
    }

    /// `f_w(t)` and the part of it that is the forecasts' variance, rad².
    fn index(&self, t_wave: f64) -> Result<(f64, f64), ForecastError> {
        let f = self.forecast(t_wave)?;
        let z = self.heave_rate_forecast(t_wave)?;
        let c = self.heave_rate_weight;
        let value = f.tilt_sq_rad2 + c * rising_mean_square(z.mean, z.variance);
        let variance = f.roll_rad.variance + f.pitch_rad.variance + c * z.variance;
        Ok((value, variance))
    }
}

impl TiltMap for DeckForecastMap {
    /// `f_w(t)` from the forecasts (NaN where there is none), gradient and Hessian zero.
    fn eval(&self, _q: [f64; 2], t_wave: f64) -> MapValue {
        MapValue {
            value: self.index(t_wave).map_or(f64::NAN, |v| v.0),
            ..MapValue::default()
        }
    }

    /// The forecasts' share of `f_w`, `σ_α² + σ_β² + c_z σ_ż²` (rad²), gradient and
    /// Hessian zero.
    fn variance(&self, _q: [f64; 2], t_wave: f64) -> MapValue {
        MapValue {
            value: self.index(t_wave).map_or(f64::NAN, |v| v.1),
            ..MapValue::default()
        }
    }

    /// `E[φ_tilt²(t)]` alone (NaN where there is no forecast).
    fn tilt_sq(&self, _q: [f64; 2], t_wave: f64) -> f64 {
        self.forecast(t_wave).map_or(f64::NAN, |f| f.tilt_sq_rad2)
    }

    fn prices_more_than_tilt(&self) -> bool {
        self.heave_rate_weight > 0.0
    }

    fn period_secs(&self) -> f64 {
        self.period_secs
    }

    /// The long-run mean of `f_w` over the predictor's window, `E[α² + β²] + c_z E[ż²]/2`
    /// (a zero-mean rate rises half the time),
    /// which sets the gate's threshold `φ_open = ρ_open √(mean)` (NaN before any sample).
    fn period_mean(&self, _q: [f64; 2], _n: usize) -> MapValue {
        let tilt = self
            .predictor
            .borrow()
            .stationary_tilt_sq()
            .unwrap_or(f64::NAN);
        let rate = self
            .heave_rate
            .borrow()
            .window_mean_square()
            .unwrap_or(f64::NAN);
        MapValue {
            value: tilt + 0.5 * self.heave_rate_weight * rate,
            ..MapValue::default()
        }
    }
}

/// The paper's Experiment-3 data, at sea: `n` Latin-hypercube points over
/// `[q_lo, q_hi] × [t_from, t_to)` (wave-clock s, the minute before the trial), the vessel
/// at `q` with heading `heading_rad` at rest, the target the squared tilt measured with `noise_deg` of Gaussian noise on the
/// angle, the time input wrapped to `t mod period_secs` (the GP's periodic input, as the
/// paper's method assumes).
///
/// # Errors
/// [`GpError`] for a bad design size or box.
#[allow(clippy::too_many_arguments)]
pub fn sample_deck(
    deck: &Deck,
    n: usize,
    q_lo: [f64; 2],
    q_hi: [f64; 2],
    heading_rad: f64,
    [t_from, t_to]: [f64; 2],
    noise_deg: f64,
    seed: u64,
) -> Result<Dataset, GpError> {
    let mut design = gp::latin_hypercube(
        n,
        &[q_lo[0], q_lo[1], t_from],
        &[q_hi[0], q_hi[1], t_to],
        seed,
    )?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x0005_ea0f_da7a);
    let mut targets = Vec::with_capacity(n);
    for a in design.chunks_exact_mut(3) {
        let pose = VesselPose {
            position_m: [a[0], a[1]],
            heading_rad,
            velocity_m_s: [0.0; 2],
        };
        let m = deck.motion(&pose, a[2]);
        let tilt_deg =
            TiltingPad::tilt_rad(m.attitude()).to_degrees() + noise_deg * standard_normal(&mut rng);
        targets.push(tilt_deg.to_radians().powi(2));
    }
    Dataset::from_flat(3, design, targets)
}

/// A sea map the world keeps up to date: the oracle needs the vessel's pose, the
/// forecast the deck's measurements.
#[derive(Debug, Clone)]
pub enum LiveDeckMap {
    /// [`DeckOracle`].
    Oracle(std::rc::Rc<DeckOracle>),
    /// [`DeckForecastMap`].
    Forecast(std::rc::Rc<DeckForecastMap>),
}

/// `E[max(X, 0)²]` for `X ~ N(μ, σ²)`: `(μ² + σ²) Φ(μ/σ) + μ σ φ(μ/σ)` (`μ₊²` for σ = 0).
#[must_use]
pub fn rising_mean_square(mean: f64, variance: f64) -> f64 {
    let sd = variance.max(0.0).sqrt();
    if sd < 1e-12 * (1.0 + mean.abs()) {
        return mean.max(0.0).powi(2);
    }
    let z = mean / sd;
    let pdf = (-0.5 * z * z).exp() / (2.0 * std::f64::consts::PI).sqrt();
    let cdf = 0.5 * erfc(-z / std::f64::consts::SQRT_2);
    (mean * mean + variance) * cdf + mean * sd * pdf
}

/// The complementary error function (Numerical Recipes' `erfcc`, relative error < 1.2e-7).
fn erfc(x: f64) -> f64 {
    let z = x.abs();
    let t = 1.0 / (1.0 + 0.5 * z);
    let poly = -z * z - 1.265_512_23
        + t * (1.000_023_68
            + t * (0.374_091_96
                + t * (0.096_784_18
                    + t * (-0.186_288_06
                        + t * (0.278_868_07
                            + t * (-1.135_203_98
                                + t * (1.488_515_87 + t * (-0.822_152_23 + t * 0.170_872_77))))))));
    let r = t * poly.exp();
    if x >= 0.0 { r } else { 2.0 - r }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rising_mean_square_matches_quadrature() {
        for (mu, var) in [
            (0.0, 1.0),
            (0.3, 0.04),
            (-0.2, 0.01),
            (1.5, 0.5),
            (-3.0, 0.2),
        ] {
            let sd: f64 = f64::sqrt(var);
            let n = 200_000;
            let (lo, hi) = (mu - 10.0 * sd, mu + 10.0 * sd);
            let h = (hi - lo) / f64::from(n);
            let num: f64 = (0..n)
                .map(|i| {
                    let x = lo + h * (f64::from(i) + 0.5);
                    let p = (-(x - mu).powi(2) / (2.0 * var)).exp()
                        / (2.0 * std::f64::consts::PI * var).sqrt();
                    x.max(0.0).powi(2) * p * h
                })
                .sum();
            let got = rising_mean_square(mu, var);
            assert!(
                (got - num).abs() < 1e-6 * (1.0 + num),
                "μ {mu} σ² {var}: {got} vs {num}"
            );
        }
        // A zero-mean rate rises half the time: E = σ²/2.
        assert!((rising_mean_square(0.0, 0.09) - 0.045).abs() < 1e-8);
        assert!((rising_mean_square(0.4, 0.0) - 0.16).abs() < 1e-15);
        assert!(rising_mean_square(-0.4, 0.0).abs() < 1e-15);
    }
}
