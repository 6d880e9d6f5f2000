//! Sea states, vessel response and deck-motion prediction (issue 21).

pub mod predictor;
