//! Why a trial could not run.

/// Why a trial could not run.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// The configuration is invalid.
    #[error(transparent)]
    Config(#[from] crate::config::ConfigError),
    /// A strategy that needs a sea (`[sea]`) was asked for without one.
    #[error("strategy `{0}` needs a deck at sea (a `[sea]` table)")]
    NeedsSea(&'static str),
    /// A GP strategy was asked for without a GP map.
    #[error("strategy `{0}` needs a GP map (a model file, or one trained with train-gp)")]
    MissingGp(&'static str),
    /// The GP map could not be built.
    #[error("GP map")]
    Gp(#[from] gp::GpError),
    /// The sea's deck could not be built (a bad record file).
    #[error("sea")]
    Sea(#[from] crate::sea::SeaError),
    /// An agent's solver could not be set up.
    #[error("{agent} MPC set-up")]
    Solver {
        /// Which agent.
        agent: &'static str,
        /// The solver's error.
        source: solver::SolveError,
    },
}
