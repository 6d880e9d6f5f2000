//! Sea states, vessel response and deck-motion prediction: beyond the paper's
//! prescribed sine, a deck that heaves, rolls and pitches irregularly in a directional
//! sea, a record of a real vessel's motion to replay, and the predictor that tells the
//! multirotor when the deck will be quiet.
//!
//! - [`spectrum`]: JONSWAP / Pierson-Moskowitz spectra, spreading, seeded realisation.
//! - [`vessel`]: closed-form RAOs of a small vessel and the deck's motion at the pad.
//! - [`record`]: a recorded deck motion (CSV: time, roll, pitch, heave) to replay.
//! - [`deck`]: the deck the world plays (a sea on a vessel, or a record), in one type.
//! - [`maps`]: the tilt maps of a deck at sea (the oracle, the forecast, the periodic
//!   GP's data).
//! - [`ar`]: one channel's AR(p) model, fitted online by Burg's method, and its forecasts.
//! - [`predictor`]: the deck-motion predictor (roll, pitch and heave channels on one
//!   sampling grid; the deck's squared tilt and heave rate).
//! - [`heading`]: the deck's quiescence against the vessel's heading (the platform's map).
//! - [`hindcast`]: the predictor's forecasts against the deck they forecast.

pub mod ar;
pub mod deck;
pub mod heading;
pub mod hindcast;
pub mod maps;
pub mod predictor;
pub mod record;
pub mod spectrum;
pub mod vessel;

pub use deck::{Deck, SeaConfig};
pub use record::DeckRecord;
pub use spectrum::{Component, SeaState};
pub use vessel::{DeckMotion, Vessel, VesselPose};

/// A bad sea state, vessel, record or predictor setting.
#[derive(Debug, thiserror::Error)]
pub enum SeaError {
    /// A parameter out of range, naming the field.
    #[error("{0}")]
    Invalid(String),
    /// A record file that cannot be read, or is larger than
    /// [`record::MAX_BYTES`] (the message names the file and the cause, once).
    #[error("{0}")]
    Read(gp::ReadError),
    /// A malformed record, naming the line and the column.
    #[error("deck record {path}, line {line}: {why}")]
    Record {
        /// The file.
        path: String,
        /// 1-based line.
        line: usize,
        /// What is wrong.
        why: String,
    },
}
