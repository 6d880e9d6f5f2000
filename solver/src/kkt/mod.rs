//! The KKT system of the QP subproblems: its stage-interleaved layout, assembly into a
//! fixed sparse pattern, and its factorisation.
//!
//! Unknowns are ordered `[u_0, λ_1, x_1, u_1, λ_2, x_2, …, λ_N, x_N, p]`: each stage's
//! dynamics multiplier stands just before the state it defines, and the global variables
//! come last, so the matrix is banded with a dense last block row (an "arrow").

pub mod assembly;
pub mod banded;
pub(crate) mod dense;
pub mod factor;
pub mod isa;
pub mod stagewise;
pub mod traits;

pub use assembly::{KktLayout, KktParts, KktPattern};
pub use banded::BandedLdlt;
pub use factor::{FaerLdlt, KktBackend};
pub use stagewise::StagewiseLdlt;
pub use traits::{FactorError, FactorInfo, KktFactor};
