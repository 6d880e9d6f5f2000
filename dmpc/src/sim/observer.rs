//! What a running trial reports: the world's [`Sample`]s every `1/SAMPLE_RATE_HZ` s and
//! the agents' solves, aborts and captured OCP instances, to a [`TrialObserver`].

use serde::{Deserialize, Serialize};

use crate::agent::{AbortReason, CommandSource, LandingPhase};
use crate::channel::AgentKind;
use crate::instance::OcpInstance;
use crate::models::multirotor::NX as MR_NX;

/// Samples per second handed to the observer.
pub(super) const SAMPLE_RATE_HZ: f64 = 50.0;

/// A snapshot of the world, for recordings and time-series plots.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Sample {
    /// Trial time, s.
    pub t_secs: f64,
    /// Multirotor state `[p, v, φ, θ]`.
    pub multirotor: [f64; MR_NX],
    /// Platform `[px, py, ψ]`.
    pub platform: [f64; 3],
    /// Pad `[α, β]`, rad.
    pub pad: [f64; 2],
    /// Tilt `φ_tilt`, deg.
    pub tilt_deg: f64,
    /// Feet height above the pad surface below them, m.
    pub height_above_deck_m: f64,
    /// Multirotor goal.
    pub multirotor_goal: [f64; 3],
    /// Platform goal.
    pub platform_goal: [f64; 2],
    /// Landing phase.
    pub phase: LandingPhase,
    /// The deck's heave at the pad, m (0 off the sea).
    #[serde(default)]
    pub deck_heave_m: f64,
}

/// Events of a trial as it runs (a recorder, a plot, a test).
pub trait TrialObserver {
    /// Called every `sample_period` of simulated time and at the end.
    fn sample(&mut self, sample: &Sample) {
        let _ = sample;
    }
    /// After each multirotor solve: predicted positions, solve time, source.
    fn multirotor_solve(
        &mut self,
        t_secs: f64,
        predicted: &[[f64; 3]],
        solve_us: f64,
        source: CommandSource,
    ) {
        let _ = (t_secs, predicted, solve_us, source);
    }
    /// After each platform solve.
    fn platform_solve(
        &mut self,
        t_secs: f64,
        predicted: &[[f64; 2]],
        solve_us: f64,
        source: CommandSource,
    ) {
        let _ = (t_secs, predicted, solve_us, source);
    }
    /// A descent was abandoned.
    fn abort(&mut self, t_secs: f64, reason: AbortReason) {
        let _ = (t_secs, reason);
    }
    /// Asked before each solve of `agent` at trial time `t_secs`: `true` records that
    /// solve's OCP as an instance file (MODEL.md §10), handed to [`Self::instance`].
    fn wants_instance(&mut self, agent: AgentKind, t_secs: f64) -> bool {
        let _ = (agent, t_secs);
        false
    }
    /// The OCP of a solve that [`Self::wants_instance`] asked for, exactly as it was
    /// solved (its initial guess is the solver's warm start).
    fn instance(&mut self, instance: OcpInstance) {
        let _ = instance;
    }
}

/// An observer that does nothing.
#[derive(Debug, Default)]
pub struct NoObserver;
impl TrialObserver for NoObserver {}

/// Keeps every sample (for plots and tests).
#[derive(Debug, Default)]
pub struct Trace {
    /// Samples in time order.
    pub samples: Vec<Sample>,
}
impl TrialObserver for Trace {
    fn sample(&mut self, sample: &Sample) {
        self.samples.push(sample.clone());
    }
}

/// Passes every event on to `inner` and keeps the samples too (a recording and a trace of
/// the same trial).
pub struct Traced<'a> {
    /// The observer every event goes to.
    pub inner: &'a mut dyn TrialObserver,
    /// The samples, in time order.
    pub trace: Trace,
}

impl std::fmt::Debug for Traced<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Traced")
            .field("samples", &self.trace.samples.len())
            .finish_non_exhaustive()
    }
}

impl<'a> Traced<'a> {
    /// `inner`, traced.
    pub fn new(inner: &'a mut dyn TrialObserver) -> Self {
        Self {
            inner,
            trace: Trace::default(),
        }
    }
}

impl TrialObserver for Traced<'_> {
    fn sample(&mut self, sample: &Sample) {
        self.trace.sample(sample);
        self.inner.sample(sample);
    }
    fn multirotor_solve(
        &mut self,
        t_secs: f64,
        predicted: &[[f64; 3]],
        solve_us: f64,
        source: CommandSource,
    ) {
        self.inner
            .multirotor_solve(t_secs, predicted, solve_us, source);
    }
    fn platform_solve(
        &mut self,
        t_secs: f64,
        predicted: &[[f64; 2]],
        solve_us: f64,
        source: CommandSource,
    ) {
        self.inner
            .platform_solve(t_secs, predicted, solve_us, source);
    }
    fn abort(&mut self, t_secs: f64, reason: AbortReason) {
        self.inner.abort(t_secs, reason);
    }
    fn wants_instance(&mut self, agent: AgentKind, t_secs: f64) -> bool {
        self.inner.wants_instance(agent, t_secs)
    }
    fn instance(&mut self, instance: OcpInstance) {
        self.inner.instance(instance);
    }
}
