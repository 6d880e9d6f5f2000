//! # dmpc
//!
//! Vehicle models, the two agents' MPCs, and (in later steps) tilt maps, landing logic,
//! strategies, the kinematic simulator and trial metrics of the learning-based
//! distributed MPC for landing a multirotor on a tilting platform (see `SPEC.md`).
//!
//! Every model is written once, generic over the scalar type, and used both inside the
//! MPCs (with dual numbers, for exact derivatives) and by the simulator (with `f64`).

#![warn(missing_docs)]

pub mod landing;
pub mod models;
pub mod mpc;
pub mod tilt;

pub use solver;
