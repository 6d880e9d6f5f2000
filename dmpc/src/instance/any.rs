//! Any instance file, an agent's OCP (versions 1 and 2) or a standard problem (version 2),
//! and its solver: what `dmpc-cli solve` and `dmpc-cli peer` read.

use solver::{Settings, Solution};

use super::standard::{StandardInstance, StandardSolver};
use super::{InstanceError, InstanceSolver, OcpInstance};
use crate::channel::AgentKind;
use crate::config::SolveMode;

/// An instance file of either kind.
#[derive(Debug, Clone, PartialEq)]
pub enum AnyInstance {
    /// One agent's OCP at one instant.
    Agent(Box<OcpInstance>),
    /// A standard problem of the literature.
    Standard(Box<StandardInstance>),
}

impl AnyInstance {
    /// Parses and validates JSON text: a file with a top-level `problem` is a standard
    /// problem, one with `agent` an agent's OCP; an object with neither is refused
    /// naming both.
    ///
    /// # Errors
    /// As [`OcpInstance::from_json`] or [`StandardInstance::from_json`].
    pub fn from_json(text: &str) -> Result<Self, InstanceError> {
        let value: serde_json::Value =
            serde_json::from_str(text).map_err(|e| InstanceError::Parse {
                path: ".".into(),
                message: e.to_string(),
            })?;
        if value.get("problem").is_some() {
            Ok(Self::Standard(Box::new(StandardInstance::from_json(text)?)))
        } else if value.is_object() && value.get("agent").is_none() {
            Err(InstanceError::Parse {
                path: ".".into(),
                message: "missing field `problem` (a standard problem) or `agent` (an agent's OCP): the file names neither".into(),
            })
        } else {
            Ok(Self::Agent(Box::new(OcpInstance::from_json(text)?)))
        }
    }

    /// Reads, parses and validates a file.
    ///
    /// # Errors
    /// As [`Self::from_json`], or [`InstanceError::Read`] (unreadable, or larger than
    /// [`MAX_INSTANCE_FILE_BYTES`](super::MAX_INSTANCE_FILE_BYTES)).
    pub fn load(path: impl AsRef<std::path::Path>) -> Result<Self, InstanceError> {
        Self::from_json(&super::read_instance_file(path.as_ref())?)
    }

    /// `(nx, nu, np)`.
    #[must_use]
    pub fn sizes(&self) -> (usize, usize, usize) {
        match self {
            Self::Agent(a) => a.sizes(),
            Self::Standard(s) => {
                let (nx, nu) = s.sizes();
                (nx, nu, 0)
            }
        }
    }

    /// Decision variables `(N+1) nx + N nu + np`.
    #[must_use]
    pub fn n_variables(&self) -> usize {
        match self {
            Self::Agent(a) => a.n_variables(),
            Self::Standard(s) => s.n_variables(),
        }
    }

    /// Horizon N.
    #[must_use]
    pub fn horizon(&self) -> usize {
        match self {
            Self::Agent(a) => a.horizon,
            Self::Standard(s) => s.horizon,
        }
    }

    /// The problem's name: `multirotor`, `platform`, `hanging chain M = 4`,
    /// `pendulum on a cart`.
    #[must_use]
    pub fn name(&self) -> String {
        match self {
            Self::Agent(a) => match a.agent {
                AgentKind::Multirotor => "multirotor".into(),
                AgentKind::Platform => "platform".into(),
            },
            Self::Standard(s) => s.name(),
        }
    }

    /// Flat initial guess `(x, u, p)`, if any.
    #[must_use]
    pub fn flat_guess(&self) -> Option<(Vec<f64>, Vec<f64>, Vec<f64>)> {
        match self {
            Self::Agent(a) => a.flat_guess(),
            Self::Standard(s) => s.flat_guess().map(|(x, u)| (x, u, Vec::new())),
        }
    }
}

/// The solver of an [`AnyInstance`].
#[derive(Debug)]
pub enum AnySolver {
    /// An agent's.
    Agent(Box<InstanceSolver>),
    /// A standard problem's.
    Standard(Box<StandardSolver>),
}

impl AnySolver {
    /// The default settings of `inst` ([`InstanceSolver::default_settings`],
    /// `StandardSolver::default_settings`).
    #[must_use]
    pub fn default_settings(inst: &AnyInstance) -> Settings {
        match inst {
            AnyInstance::Agent(a) => InstanceSolver::default_settings(a),
            AnyInstance::Standard(s) => StandardSolver::default_settings(s),
        }
    }

    /// Builds the solver.
    ///
    /// # Errors
    /// An invalid instance or a solver set-up error.
    pub fn new(inst: &AnyInstance, settings: Settings) -> Result<Self, InstanceError> {
        Ok(match inst {
            AnyInstance::Agent(a) => Self::Agent(Box::new(InstanceSolver::new(a, settings)?)),
            AnyInstance::Standard(s) => Self::Standard(Box::new(StandardSolver::new(s, settings)?)),
        })
    }

    /// Solves from the instance's initial guess.
    ///
    /// # Errors
    /// Input errors of the solver.
    pub fn solve(&mut self, mode: SolveMode) -> Result<&Solution, InstanceError> {
        match self {
            Self::Agent(s) => s.solve(mode),
            Self::Standard(s) => s.solve(mode),
        }
    }

    /// The objective at `(x, u, p)`.
    #[must_use]
    pub fn objective_at(&self, x: &[f64], u: &[f64], p: &[f64]) -> f64 {
        match self {
            Self::Agent(s) => s.objective_at(x, u, p),
            Self::Standard(s) => s.objective_at(x, u),
        }
    }
}
