//! Tilt maps of a deck at sea (issue 21, item 4), behind [`crate::tilt::TiltMap`], so the
//! landing gate and the multirotor's tilt cost use them as they use the paper's maps:
//!
//! - [`DeckOracle`]: the deck's future known exactly (no real system has it: the upper
//!   bound of what timing can do);
//! - [`DeckForecastMap`]: the deck's tilt forecast from its recent history (issue 21's
//!   predictor: mean and variance over the commit-to-contact window);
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
use super::deck::Deck;
use super::predictor::{DeckForecast, DeckPredictor, ForecastError, PredictorConfig};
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
    period_secs: f64,
}

impl DeckOracle {
    /// The oracle of `deck`, the vessel at `pose`; `period_secs` is the period its
    /// `period_mean` is said to span (the sea's peak period).
    #[must_use]
    pub fn new(deck: Deck, pose: VesselPose, period_secs: f64) -> Self {
        Self {
            deck,
            pose: Cell::new(pose),
            period_secs,
        }
    }

    /// The vessel's pose now (the world tells it every step).
    pub fn set_pose(&self, pose: VesselPose) {
        self.pose.set(pose);
    }
}

impl TiltMap for DeckOracle {
    /// `φ_tilt² = arccos(cos α cos β)²` of the deck at `t_wave`, gradient and Hessian zero.
    fn eval(&self, _q: [f64; 2], t_wave: f64) -> MapValue {
        let m = self.deck.motion(&self.pose.get(), t_wave);
        MapValue {
            value: TiltingPad::tilt_rad(m.attitude()).powi(2),
            ..MapValue::default()
        }
    }

    fn period_secs(&self) -> f64 {
        self.period_secs
    }

    /// The long-run mean of `φ_tilt²` at the current pose ([`Deck::mean_tilt_sq`]), which
    /// sets the gate's opening threshold `φ_open = ρ_open √(mean)`.
    fn period_mean(&self, _q: [f64; 2], _n: usize) -> MapValue {
        MapValue {
            value: self.deck.mean_tilt_sq(&self.pose.get()),
            ..MapValue::default()
        }
    }
}

/// The deck's tilt forecast from its own recent history ([`DeckPredictor`]): `f_w(t)` is
/// the predicted mean squared tilt `E[φ_tilt²(t)] = μ_α² + σ_α² + μ_β² + σ_β²`, so the
/// forecast's uncertainty counts as tilt (a gate that opens on it opens only where the
/// predictor is sure the deck will be quiet). A time the predictor cannot forecast (too
/// few samples, beyond its horizon) is NaN: the gate takes that as no evidence.
#[derive(Debug)]
pub struct DeckForecastMap {
    predictor: RefCell<DeckPredictor>,
    period_secs: f64,
    next_sample_secs: Cell<f64>,
    dt_secs: f64,
}

impl DeckForecastMap {
    /// An empty predictor of `config`; `period_secs` is the period its `period_mean` is
    /// said to span (the sea's peak period).
    ///
    /// # Errors
    /// [`SeaError::Invalid`] for a bad predictor configuration.
    pub fn new(config: &PredictorConfig, period_secs: f64) -> Result<Self, SeaError> {
        let predictor =
            DeckPredictor::new(config).map_err(|e| SeaError::Invalid(format!("sea.{e}")))?;
        Ok(Self {
            predictor: RefCell::new(predictor),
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

    /// Adds the deck's measured roll, pitch (rad) and heave (m) at the sampling time due
    /// (the grid time, at most one simulator step before `t_wave`). A rejected sample is
    /// dropped: the predictor's windows stay as they were.
    pub fn observe(&self, t_wave: f64, roll_rad: f64, pitch_rad: f64, heave_m: f64) {
        let due = self.next_sample_secs.get();
        let t = if due.is_finite() { due } else { t_wave };
        let _ = self
            .predictor
            .borrow_mut()
            .observe(t, roll_rad, pitch_rad, heave_m);
        self.next_sample_secs.set(t + self.dt_secs);
    }

    /// The forecast at `t_wave` (the landing logic's heave rate, the recording).
    ///
    /// # Errors
    /// The predictor's [`ForecastError`].
    pub fn forecast(&self, t_wave: f64) -> Result<DeckForecast, ForecastError> {
        self.predictor.borrow().predict(t_wave)
    }
}

impl TiltMap for DeckForecastMap {
    /// `E[φ_tilt²(t)]` from the forecast (NaN where there is none), gradient and Hessian
    /// zero.
    fn eval(&self, _q: [f64; 2], t_wave: f64) -> MapValue {
        MapValue {
            value: self.forecast(t_wave).map_or(f64::NAN, |f| f.tilt_sq_rad2),
            ..MapValue::default()
        }
    }

    /// The forecast's variance of `α² + β²`'s parts, `σ_α² + σ_β²` (rad², as a proxy of the
    /// squared tilt's), gradient and Hessian zero.
    fn variance(&self, _q: [f64; 2], t_wave: f64) -> MapValue {
        MapValue {
            value: self
                .forecast(t_wave)
                .map_or(f64::NAN, |f| f.roll_rad.variance + f.pitch_rad.variance),
            ..MapValue::default()
        }
    }

    fn period_secs(&self) -> f64 {
        self.period_secs
    }

    /// The long-run mean squared tilt of the predictor's window, which sets the gate's
    /// threshold `φ_open = ρ_open √(mean)` (NaN before any sample).
    fn period_mean(&self, _q: [f64; 2], _n: usize) -> MapValue {
        MapValue {
            value: self
                .predictor
                .borrow()
                .stationary_tilt_sq()
                .unwrap_or(f64::NAN),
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
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5ea_0f_da7a);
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
