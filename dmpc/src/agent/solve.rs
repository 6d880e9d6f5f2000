//! What both agents share about a solve: the solver's settings for a mode, which results
//! are usable, the start state clamped inside the bounds, the plan kept for the fallback
//! and the counters of where each period's command came from.
//!
//! The fallback (MODEL.md §6, step 6): a period whose solve fails (an error, a status
//! other than converged / out of iterations / out of time, or a non-finite output) is
//! commanded by the previous plan's input at the elapsed stage,
//! `u_k` with `k = ⌊(t − t_0)/δ⌋` while `0 ≤ k < N`, and after it by the agent's safe
//! action.

use serde::{Deserialize, Serialize};
use solver::{HessianMode, Settings, Status};

use crate::config::SolveMode;

/// How an agent's command of one period was obtained.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CommandSource {
    /// The solve of this period.
    Solver,
    /// The previous plan, shifted to now (the solve failed).
    PreviousPlan,
    /// The safe action (the solve failed and no plan was left).
    SafeAction,
}

/// Wall-clock solve times of an agent and its failure count.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct SolveStats {
    /// Every solve's wall time, s.
    pub times_secs: Vec<f64>,
    /// Solves that failed (error, infeasible QP or numerical failure, non-finite output).
    pub failures: u64,
    /// Periods commanded from the previous plan.
    pub fallback_plan: u64,
    /// Periods commanded by the safe action.
    pub fallback_safe: u64,
    /// SQP iterations, summed.
    pub sqp_iterations: u64,
    /// Interior-point iterations, summed.
    pub qp_iterations: u64,
}

/// A plan kept for the fallback: the inputs `u_0..u_{N−1}` and states `x_0..x_N` of the
/// last usable solve, made at `t0_secs`, stacked stage by stage.
#[derive(Debug, Clone, Default)]
pub(super) struct Plan {
    /// When the plan was made (the solve's `t`), s.
    pub(super) t0_secs: f64,
    /// `u_0..u_{N−1}`, `nu` per stage.
    pub(super) inputs: Vec<f64>,
    /// `x_0..x_N`, `nx` per stage.
    pub(super) states: Vec<f64>,
}

impl Plan {
    /// The plan's input at `now`: `u_k` with `k = ⌊(now − t_0)/dt⌋`, or `None` outside
    /// `0 ≤ k < N` (the plan is spent, or made in the future) and for an empty plan.
    pub(super) fn input_at(&self, now: f64, dt: f64, nu: usize) -> Option<&[f64]> {
        let k = ((now - self.t0_secs) / dt).floor();
        let n = self.inputs.len() / nu;
        if self.inputs.is_empty() || !(0.0..n as f64).contains(&k) {
            return None;
        }
        let k = k as usize;
        Some(&self.inputs[k * nu..(k + 1) * nu])
    }
}

/// Clamps each finite-bounded `x_i` into `[lb_i + m_i, ub_i − m_i]`, with the margin
/// `m_i = 10⁻⁶ min(1, ub_i − lb_i)`; components with an infinite bound are left alone.
pub(super) fn clamp_into(x: &mut [f64], lb: &[f64], ub: &[f64]) {
    for i in 0..x.len() {
        // Just inside, so the solver's strict interior is not at the bound.
        let margin = 1e-6 * (ub[i] - lb[i]).min(1.0);
        if lb[i].is_finite() && ub[i].is_finite() {
            x[i] = x[i].clamp(lb[i] + margin, ub[i] - margin);
        }
    }
}

/// The solver's settings for `mode`: one SQP iteration for a real-time iteration
/// ([`SolveMode::Rti`]), else up to `max_iter`, to the tolerance `tol`.
pub(super) fn settings_for(
    mode: SolveMode,
    hessian: HessianMode,
    max_iter: usize,
    tol: f64,
) -> Settings {
    Settings {
        hessian,
        max_iter: if mode == SolveMode::Rti { 1 } else { max_iter },
        tol,
        ..Settings::default()
    }
}

/// Whether a solve's `status` gives a usable command: converged, or stopped by its
/// iteration or time limit with its best iterate (a real-time iteration always stops so).
pub(super) fn usable(status: Status) -> bool {
    matches!(
        status,
        Status::Converged | Status::MaxIterations | Status::MaxTime
    )
}
