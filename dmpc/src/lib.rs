//! # dmpc
//!
//! Vehicle models, tilt maps, the two agents' MPCs, landing logic, strategies, the
//! kinematic simulator and trial metrics of the learning-based distributed MPC for
//! landing a multirotor on a tilting platform (the mathematics is written out in `docs/MODEL.md`).
//!
//! ```no_run
//! use dmpc::{MapChoice, TrialConfig, run_trial, sim::NoObserver};
//! let config = TrialConfig::default(); // proposed, harsh waves, platform from (1, 1)
//! let result = run_trial(&config, &MapChoice::Oracle, &mut NoObserver).unwrap();
//! println!("{:?} at {:.1}°", result.outcome, result.touchdown_tilt_deg);
//! ```
//!
//! Every model is written once, generic over the scalar type, and used both inside the
//! MPCs (with dual numbers, for exact derivatives) and by the simulator (with `f64`).

#![warn(missing_docs)]

pub mod agent;
pub mod channel;
pub mod config;
#[cfg(feature = "zenoh")]
pub mod distributed;
pub mod experiment;
pub mod freshness;
pub mod instance;
pub mod landing;
pub mod learn;
pub mod liveness;
pub mod models;
pub mod mpc;
#[cfg(feature = "zenoh")]
pub mod net;
pub mod realism;
pub mod ros2;
pub mod rotation;
pub mod sea;
pub mod seq;
mod serde_nan;
pub mod sim;
pub mod stats;
pub mod strategy;
pub mod tilt;
pub mod wire;

pub use config::TrialConfig;
pub use sim::{MapChoice, Outcome, TrialResult, run_trial};
pub use strategy::Strategy;

pub use solver;
