//! The deck the simulated world plays under `[sea]`: a realised sea state on a
//! vessel, or a recorded deck motion; either gives the pad's attitude, its heave and their
//! rates at any time.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use super::SeaError;
use super::predictor::PredictorConfig;
use super::record::DeckRecord;
use super::spectrum::{Component, SeaState};
use super::vessel::{DeckMotion, Vessel, VesselPose};

/// The `[sea]` table of a trial configuration: the deck moves with a vessel in a sea (or
/// replays a record) instead of the paper's prescribed sine.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SeaConfig {
    /// The sea state (`[sea.state]`).
    pub state: SeaState,
    /// The vessel (`[sea.vessel]`).
    pub vessel: Vessel,
    /// A recorded deck motion to replay instead (CSV, [`DeckRecord`]); the trial starts at
    /// `record_start_secs` into it.
    pub record: Option<PathBuf>,
    /// Where in the record the trial starts, s from its first row.
    pub record_start_secs: f64,
    /// The deck-motion predictor of strategy `predictor` (`[sea.predictor]`).
    pub predictor: PredictorConfig,
    /// How long the vessel has been at sea before the trial, s: the history the predictor
    /// starts from and the paper's periodic GP is learned from (its 50 samples are drawn
    /// over this span).
    pub history_secs: f64,
    /// Noise of the deck's heave measurement, m (its roll and pitch have
    /// `sensing.tilt_noise_deg`).
    pub heave_noise_m: f64,
    /// Noise of the deck's heave-rate measurement, m/s (an inertial navigation system's
    /// vertical velocity; our choice).
    pub heave_rate_noise_m_s: f64,
    /// `c_z`, the weight of the deck's squared rising heave rate in the maps' quiescence
    /// index `φ_tilt² + c_z max(ż, 0)²`, rad² per (m/s)². Default `(atan μ_s / v_max)²` = 0.34: a deck
    /// tilted to the friction limit (16.7°) and one rising at the touchdown speed limit
    /// (0.5 m/s) are equally bad. 0 prices tilt only, as the paper's maps do.
    pub heave_rate_weight: f64,
}

impl Default for SeaConfig {
    fn default() -> Self {
        Self {
            state: SeaState::default(),
            vessel: Vessel::default(),
            record: None,
            record_start_secs: 0.0,
            predictor: PredictorConfig::default(),
            history_secs: 60.0,
            heave_noise_m: 0.005,
            heave_rate_noise_m_s: 0.02,
            heave_rate_weight: (0.30_f64.atan() / 0.5).powi(2),
        }
    }
}

impl SeaConfig {
    /// Checks the sea state, the vessel and the record's start (not the file: [`Deck::build`]
    /// reads it).
    ///
    /// # Errors
    /// [`SeaError::Invalid`] naming the field.
    pub fn validate(&self) -> Result<(), SeaError> {
        self.state.validate()?;
        self.vessel.validate()?;
        let s = self.record_start_secs;
        if !(s.is_finite() && (0.0..=86_400.0).contains(&s)) {
            return Err(SeaError::Invalid(
                "sea.record_start_secs: must be in [0, 86400] s".into(),
            ));
        }
        self.predictor
            .validate()
            .map_err(|e| SeaError::Invalid(format!("sea.{e}")))?;
        let h = self.history_secs;
        if !(h.is_finite() && self.predictor.window_secs <= h && h <= 3600.0) {
            return Err(SeaError::Invalid(format!(
                "sea.history_secs: must be in [sea.predictor.window_secs, 3600] s, got {h}"
            )));
        }
        let n = self.heave_noise_m;
        if !(n.is_finite() && (0.0..=1.0).contains(&n)) {
            return Err(SeaError::Invalid(
                "sea.heave_noise_m: must be in [0, 1] m".into(),
            ));
        }
        let r = self.heave_rate_noise_m_s;
        if !(r.is_finite() && (0.0..=1.0).contains(&r)) {
            return Err(SeaError::Invalid(
                "sea.heave_rate_noise_m_s: must be in [0, 1] m/s".into(),
            ));
        }
        let c = self.heave_rate_weight;
        if !(c.is_finite() && (0.0..=100.0).contains(&c)) {
            return Err(SeaError::Invalid(
                "sea.heave_rate_weight: must be in [0, 100] rad²/(m/s)²".into(),
            ));
        }
        Ok(())
    }
}

/// How far the heading may move before [`Deck::motion_cached`] recomputes the RAOs, rad:
/// the RAOs change by about this fraction of themselves (0.005° of a 5° roll).
pub const RAO_HEADING_TOL_RAD: f64 = 1e-3;
/// How far the velocity may move before the RAOs are recomputed, m/s: the encounter
/// frequencies move by `k Δv` ≲ 1e-3 rad/s at the sea's peak.
pub const RAO_VELOCITY_TOL_M_S: f64 = 1e-3;

/// The RAOs of a sea's components at one heading and velocity ([`Deck::motion_cached`]).
#[derive(Debug, Clone, Default)]
pub struct RaoCache {
    key: Option<(f64, [f64; 2])>,
    encounters: Vec<(f64, [super::vessel::C; 3])>,
    /// How many times the RAOs were computed.
    pub refreshes: u64,
}

/// The deck's motion source.
#[derive(Debug, Clone, PartialEq)]
pub enum Deck {
    /// A realised sea on a vessel.
    Sea {
        /// The sea's components.
        components: Vec<Component>,
        /// The vessel.
        vessel: Vessel,
    },
    /// A recorded motion, from `start_secs` into it.
    Record {
        /// The record.
        record: DeckRecord,
        /// Record time at trial time 0, s.
        start_secs: f64,
    },
}

impl Deck {
    /// The deck of `config`, its sea realised from `seed` (or its record read).
    ///
    /// # Errors
    /// [`SeaError`] for a bad setting or an unreadable or malformed record.
    pub fn build(config: &SeaConfig, seed: u64) -> Result<Self, SeaError> {
        config.validate()?;
        match &config.record {
            Some(path) => {
                let record = DeckRecord::load(path)?;
                Ok(Deck::Record {
                    start_secs: record.span_secs()[0] + config.record_start_secs,
                    record,
                })
            }
            None => Ok(Deck::Sea {
                components: config.state.realise(seed)?,
                vessel: config.vessel.clone(),
            }),
        }
    }

    /// The deck's motion at trial time `t_secs` with the vessel at `pose` (a record
    /// ignores the pose: it was taken on its own vessel).
    #[must_use]
    pub fn motion(&self, pose: &VesselPose, t_secs: f64) -> DeckMotion {
        match self {
            Deck::Sea { components, vessel } => vessel.deck_motion(components, pose, t_secs),
            Deck::Record { record, start_secs } => record.motion_at(start_secs + t_secs),
        }
    }

    /// [`Self::motion`] with the components' RAOs kept in `cache` while the vessel's
    /// heading and velocity stay within [`RAO_HEADING_TOL_RAD`] and
    /// [`RAO_VELOCITY_TOL_M_S`] of the pose they were computed at (the phases are exact
    /// at the pose's position and time; only the quasi-steady RAOs are reused).
    pub fn motion_cached(
        &self,
        cache: &mut RaoCache,
        pose: &VesselPose,
        t_secs: f64,
    ) -> DeckMotion {
        let Deck::Sea { components, vessel } = self else {
            return self.motion(pose, t_secs);
        };
        let stale = cache.key.is_none_or(|(heading, v)| {
            (pose.heading_rad - heading).abs() > RAO_HEADING_TOL_RAD
                || (pose.velocity_m_s[0] - v[0]).hypot(pose.velocity_m_s[1] - v[1])
                    > RAO_VELOCITY_TOL_M_S
        });
        if stale || cache.encounters.len() != components.len() {
            cache.encounters.clear();
            cache
                .encounters
                .extend(components.iter().map(|c| vessel.encounter(c, pose)));
            cache.key = Some((pose.heading_rad, pose.velocity_m_s));
            cache.refreshes += 1;
        }
        vessel.deck_motion_from(
            components,
            cache.encounters.iter().copied(),
            pose.position_m,
            t_secs,
        )
    }

    /// The long-run mean of the squared tilt, rad²: for a sea, `Σ_i ½ a_i² (|H_4|² + |H_5|²)`
    /// at the pose (the variance of roll plus pitch, the small-angle `φ_tilt²`); for a
    /// record, the mean of `arccos(cos α cos β)²` over its rows.
    #[must_use]
    pub fn mean_tilt_sq(&self, pose: &VesselPose) -> f64 {
        match self {
            Deck::Sea { components, vessel } => components
                .iter()
                .map(|c| {
                    let (_, h) = vessel.encounter(c, pose);
                    let gain = h[1].0.powi(2) + h[1].1.powi(2) + h[2].0.powi(2) + h[2].1.powi(2);
                    0.5 * c.amplitude_m.powi(2) * gain
                })
                .sum(),
            Deck::Record { record, .. } => record.mean_tilt_sq(),
        }
    }

    /// The long-run mean of the deck's quiescence index `φ_tilt² + c_z max(ż, 0)²` at
    /// the pose: [`Self::mean_tilt_sq`] plus `c_z/2` [`Self::mean_heave_rate_sq`] (a
    /// zero-mean rate rises half the time); `c_z = heave_rate_weight`, rad² per (m/s)².
    #[must_use]
    pub fn mean_index(&self, pose: &VesselPose, heave_rate_weight: f64) -> f64 {
        self.mean_tilt_sq(pose) + 0.5 * heave_rate_weight * self.mean_heave_rate_sq(pose)
    }

    /// How far the deck's heave at the pad can go from its mean, m: for a sea at the
    /// pose, the smaller of the strict bound `Σ_i a_i |H_z,i|` and six standard
    /// deviations `6 √(Σ_i ½ a_i² |H_z,i|²)` (`H_z = H_3 − x_b H_5 + y_b H_4`, a Gaussian
    /// sea passes 6σ with probability 2e-9 per independent sample); for a record, its
    /// largest `|heave|`. The platform's inbox takes the multirotor's goals down to the
    /// deck's height less this ([`crate::channel::GoalInbox::set_min_altitude_m`]).
    #[must_use]
    pub fn heave_envelope_m(&self, pose: &VesselPose) -> f64 {
        match self {
            Deck::Sea { components, vessel } => {
                let (mut sum, mut var) = (0.0, 0.0);
                for c in components {
                    let (_, h) = vessel.encounter(c, pose);
                    let (re, im) = vessel.pad_heave_rao(&h);
                    let amp = c.amplitude_m * re.hypot(im);
                    sum += amp;
                    var += 0.5 * amp * amp;
                }
                sum.min(6.0 * var.sqrt())
            }
            Deck::Record { record, .. } => record.max_abs_heave_m(),
        }
    }

    /// The long-run mean of the squared heave rate at the pad, (m/s)²: for a sea,
    /// `Σ_i ½ a_i² ω_e² |H_3 − x_b H_5 + y_b H_4|²`; for a record, the mean over its
    /// segments.
    #[must_use]
    pub fn mean_heave_rate_sq(&self, pose: &VesselPose) -> f64 {
        match self {
            Deck::Sea { components, vessel } => components
                .iter()
                .map(|c| {
                    let (omega_e, h) = vessel.encounter(c, pose);
                    let (re, im) = vessel.pad_heave_rao(&h);
                    0.5 * (c.amplitude_m * omega_e).powi(2) * (re * re + im * im)
                })
                .sum(),
            Deck::Record { record, .. } => record.mean_heave_rate_sq(),
        }
    }

    /// A record of this deck's motion at a fixed pose, sampled every `dt_secs` over
    /// `[0, duration_secs]` (what `pad wave --sea` plays and what a test can replay).
    ///
    /// # Errors
    /// [`SeaError::Invalid`] for a bad step or more than [`super::record::MAX_ROWS`] rows.
    pub fn sample(
        &self,
        pose: &VesselPose,
        dt_secs: f64,
        duration_secs: f64,
    ) -> Result<DeckRecord, SeaError> {
        if !(dt_secs.is_finite()
            && dt_secs > 0.0
            && duration_secs.is_finite()
            && duration_secs > 0.0)
        {
            return Err(SeaError::Invalid(
                "deck sample: step and duration must be positive".into(),
            ));
        }
        let rows = (duration_secs / dt_secs).floor() + 1.0;
        if rows > super::record::MAX_ROWS as f64 {
            return Err(SeaError::Invalid(format!(
                "deck sample: {rows} rows, more than {}",
                super::record::MAX_ROWS
            )));
        }
        let n = rows as usize;
        let mut cols: [Vec<f64>; 4] = std::array::from_fn(|_| Vec::with_capacity(n));
        let mut cache = RaoCache::default();
        for i in 0..n {
            let t = dt_secs * i as f64;
            let m = self.motion_cached(&mut cache, pose, t);
            cols[0].push(t);
            cols[1].push(m.roll_rad.clamp(-1.5, 1.5));
            cols[2].push(m.pitch_rad.clamp(-1.5, 1.5));
            cols[3].push(m.heave_m.clamp(-20.0, 20.0));
        }
        let [t, roll, pitch, heave] = cols;
        DeckRecord::new(t, roll, pitch, heave)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_cached_raos_give_the_exact_motion_to_a_thousandth() {
        let mut c = SeaConfig::default();
        c.state.significant_height_m = 0.3;
        let deck = Deck::build(&c, 5).unwrap();
        let mut cache = RaoCache::default();
        let (mut worst, mut scale) = (0.0_f64, 0.0_f64);
        // A vessel turning at 0.25 rad/s and speeding up to 1 m/s over 10 s, at 1 kHz.
        for i in 0..10_000 {
            let t = f64::from(i) * 1e-3;
            let (psi, v) = (0.25 * t, 0.1 * t);
            let pose = VesselPose {
                position_m: [0.5 * v * t * psi.cos(), 0.5 * v * t * psi.sin()],
                heading_rad: psi,
                velocity_m_s: [v * psi.cos(), v * psi.sin()],
            };
            let exact = deck.motion(&pose, t);
            let cached = deck.motion_cached(&mut cache, &pose, t);
            for (a, b) in [
                (exact.roll_rad, cached.roll_rad),
                (exact.pitch_rad, cached.pitch_rad),
                (exact.heave_m, cached.heave_m),
                (exact.heave_rate_m_s, cached.heave_rate_m_s),
            ] {
                worst = worst.max((a - b).abs());
                scale = scale.max(a.abs());
            }
        }
        assert!(worst < 1e-3 * scale, "{worst} of {scale}");
        // Recomputed about every 4 ms of turning, not every step.
        assert!(cache.refreshes < 3000, "{}", cache.refreshes);
    }

    #[test]
    fn a_sampled_sea_replays_as_the_sea() {
        let config = SeaConfig::default();
        let deck = Deck::build(&config, 5).unwrap();
        let pose = VesselPose {
            position_m: [0.3, 0.1],
            heading_rad: 0.4,
            velocity_m_s: [0.0, 0.0],
        };
        let rec = deck.sample(&pose, 0.01, 20.0).unwrap();
        let dir = std::env::temp_dir().join(format!("dmpc-deck-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("deck.csv");
        std::fs::write(&path, rec.to_csv()).unwrap();
        let replay = Deck::build(
            &SeaConfig {
                record: Some(path),
                record_start_secs: 2.0,
                ..SeaConfig::default()
            },
            0,
        )
        .unwrap();
        // Linear interpolation of a 100 Hz record: within a small fraction of the motion.
        let mut worst: f64 = 0.0;
        for i in 0..500 {
            let t = 0.0313 * f64::from(i);
            let (a, b) = (
                deck.motion(&pose, t + 2.0),
                replay.motion(&VesselPose::default(), t),
            );
            worst = worst
                .max((a.roll_rad - b.roll_rad).abs())
                .max((a.pitch_rad - b.pitch_rad).abs());
            assert!((a.heave_m - b.heave_m).abs() < 2e-3, "t {t}");
        }
        assert!(worst < 2e-3, "worst angle error {worst} rad");
        std::fs::remove_dir_all(dir).ok();
    }

    #[test]
    fn a_missing_record_names_the_file() {
        let config = SeaConfig {
            record: Some("/nonexistent/sea.csv".into()),
            ..SeaConfig::default()
        };
        let e = Deck::build(&config, 0).unwrap_err().to_string();
        assert!(e.contains("/nonexistent/sea.csv"), "{e}");
    }
}
