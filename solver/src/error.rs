//! Typed errors of the solver. Failing to converge is a [`Status`](crate::Status), not an
//! error; errors are for input that cannot be solved at all.

use thiserror::Error;

/// Which block of decision variables an error refers to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VarKind {
    /// A state `x_k`.
    State,
    /// An input `u_k`.
    Input,
    /// A global decision variable `p` (shared by every stage).
    Global,
    /// A model parameter (changeable every call, not a decision variable).
    Param,
}

impl std::fmt::Display for VarKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::State => "state x",
            Self::Input => "input u",
            Self::Global => "global p",
            Self::Param => "parameter",
        })
    }
}

/// An invalid value in [`Settings`](crate::Settings).
#[derive(Debug, Clone, Error, PartialEq)]
pub enum SettingsError {
    /// A numeric setting is outside its admissible range.
    #[error("setting `{name}` = {value} is out of range: {expected}")]
    OutOfRange {
        /// Field name.
        name: &'static str,
        /// Offending value.
        value: f64,
        /// What the field must satisfy.
        expected: &'static str,
    },
    /// A setting that fixes the problem structure was changed after set-up.
    #[error("setting `{0}` fixes the problem structure and cannot change after set-up")]
    Immutable(&'static str),
}

/// The problem description is inconsistent: wrong dimensions, bounds or values.
#[derive(Debug, Clone, Error, PartialEq)]
pub enum ProblemError {
    /// A vector has the wrong length.
    #[error("{what}: expected length {expected}, got {got}")]
    Dimension {
        /// Which vector.
        what: &'static str,
        /// Expected length.
        expected: usize,
        /// Actual length.
        got: usize,
    },
    /// The horizon must have at least one stage.
    #[error("the horizon N must be at least 1")]
    EmptyHorizon,
    /// The automatic-differentiation width does not match the model.
    #[error("automatic differentiation width NZ = {nz} but nx + nu + np = {expected}")]
    AdWidth {
        /// The const-generic width.
        nz: usize,
        /// nx + nu + np of the model.
        expected: usize,
    },
    /// A number that must be finite is NaN or infinite.
    #[error("non-finite value {value} in {kind} {index} at stage {stage} ({what})")]
    NonFinite {
        /// Which quantity (initial state, bound, guess, parameter).
        what: &'static str,
        /// Variable block.
        kind: VarKind,
        /// Stage index (0 for global variables and parameters).
        stage: usize,
        /// Component index.
        index: usize,
        /// The value found.
        value: f64,
    },
    /// A bound is NaN, or a lower bound exceeds its upper bound.
    #[error(
        "inconsistent bounds on {kind} {index} at stage {stage}: lower {lower} > upper {upper}"
    )]
    InconsistentBounds {
        /// Variable block.
        kind: VarKind,
        /// Stage index.
        stage: usize,
        /// Component index.
        index: usize,
        /// Lower bound.
        lower: f64,
        /// Upper bound.
        upper: f64,
    },
    /// The fixed initial state violates the state bounds of stage 0.
    #[error("initial state x0[{index}] = {value} outside its bounds [{lower}, {upper}]")]
    InitialStateOutOfBounds {
        /// Component index.
        index: usize,
        /// Given value.
        value: f64,
        /// Lower bound.
        lower: f64,
        /// Upper bound.
        upper: f64,
    },
    /// A bound changed between finite and infinite after set-up, which would change the
    /// inequality structure (and so the KKT pattern).
    #[error(
        "bound on {kind} {index} at stage {stage} changed finiteness after set-up; build a new solver"
    )]
    BoundPatternChanged {
        /// Variable block.
        kind: VarKind,
        /// Stage index.
        stage: usize,
        /// Component index.
        index: usize,
    },
}

/// A model evaluation returned a non-finite value.
#[derive(Debug, Clone, Error, PartialEq)]
#[error("model evaluation at stage {stage} gave a non-finite {what}")]
pub struct EvalError {
    /// Stage index (N for the terminal stage, N + 1 for the global cost).
    pub stage: usize,
    /// Which function (dynamics, cost, constraint, derivative).
    pub what: &'static str,
}

/// A state handed to a discretiser ([`crate::discretize::rk4_step_slice`]) that does not
/// have the model's length.
#[derive(Debug, Clone, Copy, Error, PartialEq, Eq)]
#[error(
    "a step of a {expected}-state model got a state of length {state} and x_next of length {next}"
)]
pub struct StateLengthError {
    /// Length of the state `x`.
    pub state: usize,
    /// Length of the output `x_next`.
    pub next: usize,
    /// The model's state dimension `N` (both must equal it).
    pub expected: usize,
}

/// Everything that can stop a solve before it starts, or make it impossible.
#[derive(Debug, Clone, Error, PartialEq)]
pub enum SolveError {
    /// Invalid settings.
    #[error(transparent)]
    Settings(#[from] SettingsError),
    /// Inconsistent problem data.
    #[error(transparent)]
    Problem(#[from] ProblemError),
    /// The KKT pattern could not be analysed (symbolic factorisation failed).
    #[error("symbolic KKT analysis failed: {0}")]
    Symbolic(String),
}
