//! Gaussian-process regression of the tilt map, with the derivatives the MPC needs.
//!
//! Given training inputs `X = [x_1 … x_n]` (for the tilt map `a = [qx, qy, t_w]`) and
//! targets `y` (the map `f_w` in rad²), the GP with kernel `k`, noise variance σ_ω²
//! and prior mean `m` has, with `K = k(X, X) + σ_ω² I = L Lᵀ` and
//! `α = K⁻¹ (y − m)`,
//!
//! ```text
//! μ(a)  = m + k(a, X) α                       (posterior mean, paper eq. mean)
//! σ²(a) = k(a, a) − k(a, X) K⁻¹ k(X, a)       (latent variance, paper eq. var)
//! log p(y | X, θ) = −½ (y − m)ᵀ α − Σ log L_ii − (n/2) log 2π
//! ```
//!
//! The crate provides
//! * [`Kernel`]: SE, Matérn 3/2 and 5/2 with ARD length scales, a periodic kernel,
//!   constants, and sums and products of them (`k1 + k2`, `k1 * k2`);
//! * [`GaussianProcess`]: exact conditioning (Cholesky with jitter escalation), the log
//!   marginal likelihood and its analytic gradient in the log-hyperparameters;
//! * prediction at one point or in batch, with gradient and Hessian with respect to a
//!   chosen subset of input dimensions, allocation-free through a [`Workspace`];
//! * [`fit`]: ML-II by a bounded (projected) L-BFGS with seeded multi-start;
//! * [`latin_hypercube`]: seeded Latin hypercube sampling over a box;
//! * [`OnlineGp`]: a sliding window over the newest `N_d` observations, re-conditioned
//!   by O(n²) Cholesky updates and downdates;
//! * [`ModelFile`]: the JSON model file, validated and re-factorised on load;
//! * [`read_bounded`]: a file read with a size limit, used by every file reader of the
//!   workspace.
#![warn(missing_docs)]

mod bounded;
mod error;
mod fit;
mod gp;
mod kernel;
mod lhs;
mod linalg;
mod model;
mod online;
mod optim;
mod predict;

pub use bounded::{ReadError, read_bounded, read_text_bounded};
pub use error::{
    GpError, MAX_EXACT_POINTS, Result, check_exact_size, fit_flops_per_evaluation, gram_bytes,
};
pub use fit::{
    FitOutcome, FitProgress, FitSettings, HyperBound, MAX_RESTARTS, RestartReport, fit,
    fit_with_progress,
};
pub use gp::{
    Dataset, GaussianProcess, GpBuilder, InputPeriod, PriorMean, log_marginal_likelihood_at,
};
pub use kernel::{Kernel, MAX_KERNEL_NODES};
pub use lhs::latin_hypercube;
pub use linalg::JitterSettings;
pub use model::{MAX_MODEL_FILE_BYTES, MODEL_FILE_VERSION, ModelFile};
pub use online::OnlineGp;
pub use optim::{BoundedLbfgs, OptimReport, OptimStatus};
pub use predict::{BatchDerivatives, Derivatives, PosteriorDerivatives, Workspace};
