//! Tilt maps of a deck at sea (issue 21, item 4), behind [`crate::tilt::TiltMap`], so the
//! landing gate and the multirotor's tilt cost use them as they use the paper's maps:
//!
//! - [`DeckOracle`]: the deck's future known exactly (no real system has it: the upper
//!   bound of what timing can do);
//! - [`sample_deck`]: the data the paper's method learns its periodic GP from, the deck's
//!   tilt measured over the minute before the trial (the GP itself is [`crate::tilt::GpMap`]).
//!
//! On a rigid deck the tilt is the same wherever on the deck one lands, and a homogeneous
//! sea has the same statistics wherever the vessel is, so these maps do not depend on the
//! query position `q`: their gradients and Hessians in `q` are exactly zero (see
//! `docs/DECISIONS.md`). A map's time is the trial's wave clock.

use std::cell::Cell;

use gp::{Dataset, GpError};
use rand::SeedableRng;
use rand::rngs::ChaCha8Rng;

use super::deck::Deck;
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

/// The paper's Experiment-3 data, at sea: `n` Latin-hypercube points over
/// `[q_lo, q_hi] × [−history_secs, 0)`, the vessel at `q` with heading `heading_rad` at
/// rest, the target the squared tilt measured with `noise_deg` of Gaussian noise on the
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
    history_secs: f64,
    noise_deg: f64,
    seed: u64,
) -> Result<Dataset, GpError> {
    let mut design = gp::latin_hypercube(
        n,
        &[q_lo[0], q_lo[1], -history_secs],
        &[q_hi[0], q_hi[1], 0.0],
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
