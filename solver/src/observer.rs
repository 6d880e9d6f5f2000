//! Per-iteration statistics reported to an observer; the solver itself never prints.

use std::time::Duration;

/// Statistics of one SQP iteration.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct IterationStats {
    /// SQP iteration number within the call (0-based).
    pub iteration: usize,
    /// Objective at the linearisation point.
    pub objective: f64,
    /// Scaled KKT residual at the linearisation point.
    pub kkt_residual: f64,
    /// Stationarity.
    pub stationarity: f64,
    /// Primal infeasibility.
    pub primal_residual: f64,
    /// Complementarity.
    pub complementarity: f64,
    /// Interior-point iterations of this iteration's QP.
    pub qp_iterations: usize,
    /// Final barrier parameter (average complementarity) of the QP.
    pub qp_mu: f64,
    /// Line-search step accepted.
    pub step: f64,
    /// `‖Δw‖∞` of the QP step.
    pub step_norm: f64,
    /// Merit penalty parameter.
    pub merit_penalty: f64,
    /// Primal shift added by the inertia correction (0 if none).
    pub inertia_shift: f64,
    /// Pivots replaced by dynamic regularisation, summed over the QP's factorisations.
    pub dynamic_reg_count: usize,
    /// Time spent evaluating the model and its derivatives.
    pub time_eval: Duration,
    /// Time spent assembling and factorising KKT matrices.
    pub time_factor: Duration,
    /// Time spent in triangular solves and refinement.
    pub time_solve: Duration,
    /// Time of the whole iteration.
    pub time_total: Duration,
}

/// Receives [`IterationStats`] after every SQP iteration.
pub trait Observer {
    /// Called once per SQP iteration.
    fn observe(&mut self, stats: &IterationStats);
}

/// An observer that records nothing.
#[derive(Debug, Clone, Copy, Default)]
pub struct NoObserver;

impl Observer for NoObserver {
    fn observe(&mut self, _stats: &IterationStats) {}
}

impl<F: FnMut(&IterationStats)> Observer for F {
    fn observe(&mut self, stats: &IterationStats) {
        self(stats);
    }
}
