//! The solution of one call: a plain struct with public fields.

use std::time::Duration;

use crate::status::Status;

/// Primal and dual solution of the OCP and statistics of the call.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Solution {
    /// Why the call stopped.
    pub status: Status,
    /// States `x_0..x_N`, `(N+1) × nx`, stage-major.
    pub x: Vec<f64>,
    /// Inputs `u_0..u_{N-1}`, `N × nu`, stage-major.
    pub u: Vec<f64>,
    /// Global decision variables `p`.
    pub p: Vec<f64>,
    /// Multipliers of the dynamics `x_{k+1} = f_k`, `N × nx` (λ_1..λ_N).
    pub lambda: Vec<f64>,
    /// Objective value.
    pub objective: f64,
    /// Scaled KKT residual (max of the three below, stationarity scaled by the multipliers)
    /// at the last point evaluated; NaN (like the three below) when the functions could not
    /// be evaluated at the returned point ([`Status::NumericalFailure`](crate::Status)).
    pub kkt_residual: f64,
    /// Stationarity `‖∇L‖∞`.
    pub stationarity: f64,
    /// Primal infeasibility: dynamics defects, bound and inequality violations, `∞`-norm.
    pub primal_residual: f64,
    /// Complementarity `max_i |z_i s_i|`.
    pub complementarity: f64,
    /// SQP iterations of this call.
    pub iterations: usize,
    /// Interior-point iterations of this call, summed over its QPs.
    pub qp_iterations: usize,
    /// Wall time of this call.
    pub solve_time: Duration,
    /// State dimension (for [`Solution::state`]).
    pub nx: usize,
    /// Input dimension (for [`Solution::input`]).
    pub nu: usize,
}

impl Solution {
    /// State `x_k`.
    #[must_use]
    pub fn state(&self, k: usize) -> &[f64] {
        &self.x[k * self.nx..(k + 1) * self.nx]
    }

    /// Input `u_k`.
    #[must_use]
    pub fn input(&self, k: usize) -> &[f64] {
        &self.u[k * self.nu..(k + 1) * self.nu]
    }
}
