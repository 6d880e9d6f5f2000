//! # dmpc-solver
//!
//! A sparse multiple-shooting solver for optimal-control problems with *global* decision
//! variables (such as the artificial goal of a distributed MPC):
//!
//! ```text
//! min_{x,u,p}  Σ_{k<N} [½‖r_k‖² + l_k](x_k,u_k,p) + [½‖r_N‖² + l_N](x_N,p) + [½‖r_p‖² + l_p](p)
//! s.t.         x_0 = x̄_0,  x_{k+1} = f_k(x_k,u_k,p),  g_k(x_k,u_k,p) ≤ 0,  g_N(x_N,p) ≤ 0,
//!              box bounds on every x_k, u_k and on p.
//! ```
//!
//! * Models are written once, generic over the scalar ([`OcpModel`]); exact Jacobians and
//!   Hessians come from static-size dual numbers ([`AutoDiff`]).
//! * SQP ([`Solver`]) with an ℓ1-merit line search, Gauss-Newton or exact Hessian
//!   ([`HessianMode`]), to convergence or as a real-time iteration.
//! * Each QP is solved by a Mehrotra predictor-corrector interior-point method ([`ipm`]);
//!   each of its Newton systems is one KKT matrix in stage-interleaved order
//!   `[u_0, λ_1, x_1, u_1, …, λ_N, x_N, p]` ([`kkt`]), factorised by faer's sparse LDLᵀ with
//!   static and dynamic regularisation, symbolic analysis once, iterative refinement and
//!   inertia correction.
//! * No heap allocation inside a solve after [`Solver::new`]; failing to converge is a
//!   [`Status`] that comes with the best iterate; bad input is a typed error.

#![warn(missing_docs)]

pub mod autodiff;
pub mod discretize;
pub mod error;
pub mod fd;
pub mod functions;
pub mod ipm;
pub mod kkt;
pub mod observer;
pub mod problem;
pub mod settings;
pub mod solution;
pub mod sqp;
pub mod standard;
pub mod status;

pub use autodiff::AutoDiff;
pub use error::{EvalError, ProblemError, SettingsError, SolveError, StateLengthError, VarKind};
pub use functions::{HessianRequest, OcpFunctions, Stage, StageEval};
pub use observer::{IterationStats, NoObserver, Observer};
pub use problem::{Bounds, OcpDims, OcpModel, Scalar};
pub use settings::{HessianMode, LinearSolver, Settings, WarmStart};
pub use solution::Solution;
pub use sqp::Solver;
pub use status::Status;
