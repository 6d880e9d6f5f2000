//! # dmpc-test-support
//!
//! What dmpc's tests share, and nothing else (a dev-dependency only; it depends on no crate
//! of ours):
//!
//! * [`rng`]: three small seeded generators of 64-bit integers, each turned into uniform
//!   `f64` the same way (the top 53 bits, `u = (s ≫ 11) / 2⁵³ ∈ [0, 1)`). Tests need
//!   reproducible numbers, not statistical quality, and no `rand` dependency; each test keeps
//!   the generator its seeds and cases were chosen with.
//! * [`python`]: the Python interpreter of the independent test peers (`$DMPC_PYTHON`, else
//!   `<workspace>/.venv/bin/python`, which `scripts/setup.sh` makes), checked to import the
//!   modules a test needs.

#![warn(missing_docs)]

pub mod python;
pub mod rng;

pub use python::{
    MissingPython, find_python, python_candidate, python_importing, python_with, workspace_root,
};
pub use rng::{Lcg64, SplitMix64, XorShift64};
