//! The two agents (MODEL.md §5): each solves its own OCP at its own rate from its own pose
//! measurement and the last goal received from the other, and sends its goal back.
//!
//! The multirotor runs the landing logic of MODEL.md §6 ([`LandingPhase`]). A failed solve
//! never stops an agent: it falls back to the previous plan, shifted to the current time,
//! while that plan lasts, and then to a safe action (the multirotor holds the holding
//! height, the platform stops); every failure is counted.

use std::rc::Rc;

use serde::{Deserialize, Serialize};
use solver::{AutoDiff, HessianMode, Settings, SolveError, Solver, Status};

use crate::channel::{AgentKind, GoalInbox, GoalMessage, Rejection};
use crate::config::GateStatistic;
use crate::config::{CarrierKind, MultirotorConfig, PlatformConfig, SolveMode, TouchdownConfig};
use crate::freshness::{FreshnessLimits, PeerGoal};
use crate::instance::{self, OcpInstance};
use crate::landing;
use crate::models::carrier::NU as CARRIER_NU;
use crate::models::multirotor::{NU as MR_NU, NX as MR_NX};
use crate::models::unicycle::NX as UC_NX;
use crate::models::{Carrier, TiltingPad};
use crate::mpc::multirotor::{self, MultirotorOcp, Param};
use crate::mpc::platform::{self, CarrierOcp, HeadingTerm, PlatformOcp, PlatformWeights};
use crate::mpc::usv_platform::{self, UsvPlatformOcp};
use crate::sea::heading::HeadingMap;
use crate::strategy::{self, Strategy};
use crate::tilt::{TiltMap, rms_tilt_over_period};

/// Phases sampled per period to compute the rms tilt at the landing location.
const RMS_PHASES: usize = 40;

/// The largest turn over the platform's horizon, rad, with which a vessel with the heading
/// term at sea reports "landing possible" (8.6°; held up to twice that).
pub const HEADING_SETTLED_RAD: f64 = 0.15;

/// The smallest gate threshold φ_open, deg: half the pad's 0.5° quantum. A tilt finer than
/// that cannot be timed, and on a still deck the relative φ_open (`ρ_open · 0`) would be 0
/// and λ_u* infinite (docs/DECISIONS.md, "A still deck").
pub const PHI_OPEN_FLOOR_DEG: f64 = 0.25;

/// The touchdown guard's share of the touchdown speed limit `v_td`: a descent whose last
/// plan, with the pad's motion at the contact, meets the deck faster than `0.9 v_td`
/// aborts, leaving the rest for what the plan does not model.
pub const GUARD_SPEED_FRACTION: f64 = 0.9;

/// The touchdown guard's share of the friction angle `atan μ_s`: a descent whose last plan
/// meets the deck where the map's bound on the tilt exceeds `0.9 atan μ_s` aborts.
pub const GUARD_FRICTION_FRACTION: f64 = 0.9;

/// How far ahead the touchdown guard looks for the plan's contact, s: the plan made while
/// the goal still descends lands later than it says, and a contact this near can still be
/// braked (from 0.5 m/s at 7 m/s² of spare thrust in 36 mm).
pub const GUARD_LOOKAHEAD_SECS: f64 = 0.3;

/// The window over which the touchdown guard takes the deck's heave rate from its
/// measured heave, s: five 50 Hz periods, so 5 mm of noise on the heave is 0.07 m/s on the
/// rate.
pub const HEAVE_RATE_WINDOW_SECS: f64 = 0.1;

/// The window over which the approach takes the deck's crest from its measured heave, s:
/// longer than the sea's wave periods (about 2 s at `H_s` 0.4 m), so a vehicle holding
/// above the crest is not caught by the deck rising under it.
pub const HEAVE_CREST_WINDOW_SECS: f64 = 3.0;

/// Why the touchdown guard aborts a descent ([`MultirotorAgent::touchdown_guard`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum GuardTrip {
    /// Faster than the speed margin, or too far off the pad's centre.
    FastOrOff,
    /// The map's bound on the tilt beyond the friction margin.
    MapSteep,
    /// The deck's measured tilt, carried on at its rate to the contact, beyond the
    /// friction margin while the map's bound was not.
    MeasuredSteep,
}

/// Where the multirotor is in the landing logic (MODEL.md §6).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LandingPhase {
    /// Coupling in x-y at the holding height above the deck.
    Approach,
    /// Landing allowed (latched): coupling to the deck, tilt term active.
    Descent,
}

/// Why the multirotor abandoned a descent.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum AbortReason {
    /// The platform's goal is stale: nothing newer for the silence limit, or it arrived
    /// older than the delay limit ([`crate::freshness`]).
    StaleGoal,
    /// The platform no longer reports "landing possible".
    LandingNotPossible,
    /// The solver failed during the descent.
    SolverFailure,
    /// The map has too few of its own measurements near the landing point at the
    /// horizon's wave phases (`multirotor.gate.min_samples`).
    MapUncertain,
    /// The last plan reaches the deck within its horizon faster than the touchdown's speed
    /// margin, or when the map's bound on the tilt there is beyond its friction margin
    /// ([`MultirotorAgent::touchdown_guard`]).
    UnsafeTouchdown,
}

/// The gate's view of the map over one horizon ([`MultirotorAgent::gate_prediction`]).
#[derive(Debug, Clone, Copy)]
struct GatePrediction {
    /// `φ_open`, rad (0 without a map).
    phi_open_rad: f64,
    /// The gate can close at the landing location.
    can_close: bool,
    /// `ū`, the horizon's mean upper confidence bound of `f_w`, rad².
    mean_ucb: f64,
    /// `φ̄ = √max(0, max_k u_k)`, the largest tilt the map predicts over the horizon, rad
    /// (π/2 when a query failed: the worst the deck can be).
    max_tilt_rad: f64,
    /// `λ_u`, 1/rad².
    lambda_u: f64,
    /// The map has the evidence to land (always, for a map whose evidence is not counted).
    evidence: bool,
    /// `κ` of the bound `μ + κ σ` (0 on a map whose evidence is not counted).
    kappa: f64,
}

impl Default for GatePrediction {
    /// No map: no gate.
    fn default() -> Self {
        Self {
            phi_open_rad: 0.0,
            can_close: false,
            mean_ucb: 0.0,
            max_tilt_rad: 0.0,
            lambda_u: 0.0,
            evidence: true,
            kappa: 0.0,
        }
    }
}

impl AbortReason {
    /// The kebab-case name (as in the JSON).
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            AbortReason::StaleGoal => "stale-goal",
            AbortReason::LandingNotPossible => "landing-not-possible",
            AbortReason::SolverFailure => "solver-failure",
            AbortReason::MapUncertain => "map-uncertain",
            AbortReason::UnsafeTouchdown => "unsafe-touchdown",
        }
    }
}

/// The multirotor stopped trying to land: `multirotor.max_aborted_descents` descents were
/// aborted. It then holds at the holding height; the simulator ends the trial as
/// [`crate::Outcome::GaveUp`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GiveUp {
    /// Trial time of the last abort, s.
    pub t_secs: f64,
    /// Descents aborted.
    pub aborted_descents: u64,
    /// Why the last one was aborted.
    pub last_abort: AbortReason,
}

impl std::fmt::Display for GiveUp {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "gave-up: {} aborted descents (last: {}) at {:.3} s",
            self.aborted_descents,
            self.last_abort.name(),
            self.t_secs
        )
    }
}

/// The aborted descents and their bound: the `bound`-th abort gives up.
#[derive(Debug, Clone)]
struct AbortCount {
    aborts: u64,
    bound: u64,
    gave_up: Option<GiveUp>,
}

impl AbortCount {
    fn record(&mut self, reason: AbortReason, now_secs: f64) {
        self.aborts += 1;
        if self.aborts >= self.bound && self.gave_up.is_none() {
            self.gave_up = Some(GiveUp {
                t_secs: now_secs,
                aborted_descents: self.aborts,
                last_abort: reason,
            });
        }
    }
}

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

/// A plan kept for the fallback: inputs from the solve at `t0`, step `dt`.
#[derive(Debug, Clone, Default)]
struct Plan {
    t0_secs: f64,
    inputs: Vec<f64>,
    states: Vec<f64>,
}

impl Plan {
    fn input_at(&self, now: f64, dt: f64, nu: usize) -> Option<&[f64]> {
        let k = ((now - self.t0_secs) / dt).floor();
        let n = self.inputs.len() / nu;
        if self.inputs.is_empty() || !(0.0..n as f64).contains(&k) {
            return None;
        }
        let k = k as usize;
        Some(&self.inputs[k * nu..(k + 1) * nu])
    }
}

fn clamp_into(x: &mut [f64], lb: &[f64], ub: &[f64]) {
    for i in 0..x.len() {
        // Just inside, so the solver's strict interior is not at the bound.
        let margin = 1e-6 * (ub[i] - lb[i]).min(1.0);
        if lb[i].is_finite() && ub[i].is_finite() {
            x[i] = x[i].clamp(lb[i] + margin, ub[i] - margin);
        }
    }
}

fn settings_for(mode: SolveMode, hessian: HessianMode, max_iter: usize, tol: f64) -> Settings {
    Settings {
        hessian,
        max_iter: if mode == SolveMode::Rti { 1 } else { max_iter },
        tol,
        ..Settings::default()
    }
}

fn usable(status: Status) -> bool {
    matches!(
        status,
        Status::Converged | Status::MaxIterations | Status::MaxTime
    )
}

/// What the multirotor decided in one period.
#[derive(Debug, Clone)]
pub struct MultirotorDecision {
    /// Command `[φ_c, θ_c, T]` to hold until the next period.
    pub input: [f64; MR_NU],
    /// Its goal message.
    pub message: GoalMessage,
    /// Landing phase after this period.
    pub phase: LandingPhase,
    /// Where the command came from.
    pub source: CommandSource,
    /// An abort in this period.
    pub abort: Option<AbortReason>,
    /// The predicted positions `p_0..p_N` of this solve (empty after a failure).
    pub predicted_positions: Vec<[f64; 3]>,
    /// `φ_open` used by the gate this period, rad (0 without a map).
    pub phi_open_rad: f64,
    /// The rms tilt predicted over the horizon at the platform's goal, rad.
    pub predicted_rms_tilt_rad: f64,
}

/// The multirotor agent.
#[derive(Debug)]
pub struct MultirotorAgent {
    config: MultirotorConfig,
    strategy: Strategy,
    deck_height_m: f64,
    pad_side_m: f64,
    /// The holding altitude above the deck centre of the last period, m
    /// ([`MultirotorAgent::holding_altitude_m`]); the safe action holds it.
    hold_above_deck_m: f64,
    /// The deck's measured heave, m ([`MultirotorAgent::set_deck_heave`]).
    deck_heave_m: f64,
    /// The touchdown's limits the guard keeps a margin to
    /// ([`MultirotorAgent::set_touchdown_limits`]).
    touchdown: TouchdownConfig,
    /// The pad's largest tilt rate, rad/s (the guard's bound on the deck's motion at an
    /// off-centre contact).
    pad_rate_rad_s: f64,
    /// The deck's measured tilt, rad ([`MultirotorAgent::set_deck_tilt`]; `None` off the
    /// sea, where the vehicle does not measure the deck).
    deck_tilt_rad: Option<f64>,
    /// The touchdown guard measured the deck steeper than the map's bound allowed
    /// ([`GuardTrip::MeasuredSteep`]): the descent does not latch again on this map.
    map_contradicted: bool,
    /// The deck's measured heave of the last [`HEAVE_CREST_WINDOW_SECS`], `(t, heave)`
    /// ([`MultirotorAgent::heave_crest_m`]).
    crest_history: std::collections::VecDeque<(f64, f64)>,
    /// The deck's measured heave and tilt of the last [`HEAVE_RATE_WINDOW_SECS`],
    /// `(t, heave, tilt)` (the tilt NaN while not measured).
    heave_history: std::collections::VecDeque<(f64, f64, f64)>,
    solver: Solver<AutoDiff<MultirotorOcp, { multirotor::NZ }>>,
    goal_lb: [f64; 3],
    goal_ub: [f64; 3],
    state_lb: [f64; MR_NX],
    state_ub: [f64; MR_NX],
    map: Option<Rc<dyn TiltMap>>,
    inbox: GoalInbox,
    peer: PeerGoal,
    phase: LandingPhase,
    goal: [f64; 3],
    seq: u64,
    plan: Plan,
    stats: SolveStats,
    aborts: AbortCount,
    stale_periods: u64,
    /// Whether the solver holds a usable previous solution (its warm start).
    warm: bool,
    capture: bool,
    captured: Option<Box<OcpInstance>>,
}

impl MultirotorAgent {
    /// Builds the agent and its solver; the deck is at `deck_height_m` (its centre), the
    /// pad `pad_side_m` wide.
    ///
    /// # Errors
    /// A solver set-up error (bad bounds or settings).
    pub fn new(
        config: &MultirotorConfig,
        strategy: Strategy,
        deck_height_m: f64,
        pad_side_m: f64,
        arena_half_width: f64,
        map: Option<Rc<dyn TiltMap>>,
    ) -> Result<Self, SolveError> {
        let a = arena_half_width;
        let ocp = MultirotorOcp {
            model: config.model.clone(),
            horizon: config.mpc.horizon,
            dt_secs: config.mpc.dt_secs,
            weights: config.weights.clone(),
            goal_lb: [-a, -a, deck_height_m],
            goal_ub: [a, a, deck_height_m + 3.0],
            holding_height_m: config.holding_height_m,
            speed_penalty: config.speed_penalty,
        };
        let bounds = ocp.bounds();
        let (state_lb, state_ub) = ocp.model.state_bounds();
        let (goal_lb, goal_ub) = (ocp.goal_lb, ocp.goal_ub);
        // Gauss-Newton, and in a converged solve the exact Hessian once Gauss-Newton
        // contracts slowly (the approach: 13 SQP iterations down to 4-6; a real-time
        // iteration is the Gauss-Newton step either way).
        let settings = settings_for(
            config.mpc.mode,
            HessianMode::Hybrid,
            config.mpc.max_iter,
            config.mpc.tol,
        );
        let solver = Solver::new(AutoDiff::new(ocp)?, &bounds, settings)?;
        let mut goal = config.start_m;
        goal[2] = goal[2].max(deck_height_m);
        Ok(Self {
            config: config.clone(),
            strategy,
            deck_height_m,
            pad_side_m,
            hold_above_deck_m: config.holding_height_m + landing::HOLDING_MARGIN_M,
            deck_heave_m: 0.0,
            touchdown: TouchdownConfig::default(),
            pad_rate_rad_s: TiltingPad::default().max_rate_rad_s,
            deck_tilt_rad: None,
            map_contradicted: false,
            crest_history: std::collections::VecDeque::new(),
            heave_history: std::collections::VecDeque::new(),
            solver,
            goal_lb,
            goal_ub,
            state_lb,
            state_ub,
            map: if strategy.multirotor_uses_map() {
                map
            } else {
                None
            },
            inbox: GoalInbox::new(AgentKind::Platform, a, deck_height_m),
            peer: PeerGoal::default(),
            phase: LandingPhase::Approach,
            goal,
            seq: 0,
            plan: Plan::default(),
            stats: SolveStats::default(),
            aborts: AbortCount {
                aborts: 0,
                bound: config.max_aborted_descents,
                gave_up: None,
            },
            stale_periods: 0,
            warm: false,
            capture: false,
            captured: None,
        })
    }

    /// Forgets the other agent's last goal: it was lost (nothing stale is acted on) or
    /// it restarted (its numbers start again, and its next goals are taken whatever the
    /// last accepted sequence number was).
    pub fn forget_peer_goal(&mut self) {
        self.inbox.reset();
    }

    /// Offers a received message to the inbox (rejected ones are counted there).
    ///
    /// # Errors
    /// Why the inbox rejected it ([`Rejection`]).
    pub fn receive(&mut self, msg: &GoalMessage) -> Result<(), Rejection> {
        self.inbox.offer(msg)
    }

    /// The inbox (counters of rejected messages).
    #[must_use]
    pub fn inbox(&self) -> &GoalInbox {
        &self.inbox
    }

    /// Solve statistics.
    #[must_use]
    pub fn stats(&self) -> &SolveStats {
        &self.stats
    }

    /// The strategy.
    #[must_use]
    pub fn strategy(&self) -> Strategy {
        self.strategy
    }

    /// Descents abandoned.
    #[must_use]
    pub fn aborts(&self) -> u64 {
        self.aborts.aborts
    }

    /// Periods in which the platform's goal was not fresh.
    #[must_use]
    pub fn stale_periods(&self) -> u64 {
        self.stale_periods
    }

    /// Whether, when and why the multirotor gave up landing.
    #[must_use]
    pub fn gave_up(&self) -> Option<GiveUp> {
        self.aborts.gave_up
    }

    /// Current phase.
    #[must_use]
    pub fn phase(&self) -> LandingPhase {
        self.phase
    }

    /// The current goal `g^m`.
    #[must_use]
    pub fn goal(&self) -> [f64; 3] {
        self.goal
    }

    /// Asks the next [`Self::step`] to record its OCP as an instance file (MODEL.md §10).
    pub fn capture_next_solve(&mut self) {
        self.capture = true;
    }

    /// The OCP recorded by the last step after [`Self::capture_next_solve`].
    pub fn take_captured(&mut self) -> Option<OcpInstance> {
        self.captured.take().map(|b| *b)
    }

    /// The instance of the solve about to run: the OCP in the solver, the goal box with
    /// its trust region, `x_0`, θ, and the solver's start as the initial guess.
    #[allow(clippy::too_many_arguments)]
    fn instance_of(
        &mut self,
        now_secs: f64,
        t_wave_secs: f64,
        x0: &[f64; MR_NX],
        param: &[f64; multirotor::N_PARAM],
        lambda_u: f64,
        lb: [f64; 3],
        ub: [f64; 3],
    ) -> OcpInstance {
        let ocp = self.solver.functions_mut().model().clone();
        let bounds = ocp.bounds().with_global_bounds(&lb, &ub);
        let prev = self.solver.solution();
        let guess = instance::solver_start(
            self.warm
                .then_some((prev.x.as_slice(), prev.u.as_slice(), prev.p.as_slice())),
            x0,
            &bounds,
            ocp.horizon,
        );
        let settings = self.solver.settings();
        OcpInstance {
            format: instance::INSTANCE_FORMAT.into(),
            version: instance::INSTANCE_VERSION,
            agent: AgentKind::Multirotor,
            source: Some(instance::InstanceSource {
                strategy: Some(self.strategy.name().into()),
                seed: None,
                phase: Some(
                    match self.phase {
                        LandingPhase::Approach => "approach",
                        LandingPhase::Descent => "descent",
                    }
                    .into(),
                ),
                note: None,
            }),
            t0_secs: now_secs,
            t_wave_secs,
            horizon: ocp.horizon,
            dt_secs: ocp.dt_secs,
            x0: x0.to_vec(),
            multirotor: Some(instance::MultirotorSpec {
                model: (&ocp.model).into(),
                weights: instance::MultirotorWeightsSpec {
                    q: ocp.weights.q,
                    r: ocp.weights.r,
                    w: ocp.weights.w,
                },
                holding_height_m: ocp.holding_height_m,
                speed_penalty: ocp.speed_penalty,
                goal_lb: lb,
                goal_ub: ub,
                landing: self.phase == LandingPhase::Descent,
                lambda_u,
                platform_goal: [param[0], param[1]],
                coupling_altitude_m: param[2],
                tilt_weight: param[3],
                deck_height_m: param[4],
            }),
            platform: None,
            map: self.map.as_ref().and_then(|m| m.spec()),
            initial_guess: Some(guess),
            solver: Some(instance::SolverSpec {
                hessian: settings.hessian.into(),
                mode: self.config.mpc.mode,
                tol: settings.tol,
                max_iter: self.config.mpc.max_iter,
            }),
        }
    }

    /// `(φ_open, φ_rms,period)` at the landing location `q*`, rad: the configured or
    /// relative threshold `ρ_open φ_rms,period(q*)`, at least [`PHI_OPEN_FLOOR_DEG`] and
    /// `gate.open_below_deg`.
    fn phi_open(&self, map: &dyn TiltMap, q: [f64; 2]) -> (f64, f64) {
        let rms = rms_tilt_over_period(map, q, RMS_PHASES);
        let phi = match self.config.phi_open_deg {
            Some(deg) => deg.to_radians(),
            None => self.config.rho_open * rms,
        };
        let floor = self
            .config
            .gate
            .open_below_deg
            .unwrap_or(PHI_OPEN_FLOOR_DEG)
            .max(PHI_OPEN_FLOOR_DEG);
        (phi.max(floor.to_radians()), rms)
    }

    /// The gate's view of the map at the landing location `q*` over the horizon (MODEL.md §6,
    /// 7.2; docs/DECISIONS.md, "Landing gate under map uncertainty"). On a map that learns
    /// online (one that counts its own measurements, [`TiltMap::samples_near`]) each stage
    /// takes the upper confidence bound of the squared tilt, `u_k = μ_k + κ σ_k` (rad²,
    /// `σ_k` the latent standard deviation); on any other map `u_k = μ_k`. Their mean
    /// `ū = max(0, (1/N) Σ_k u_k)` times the gate: it is open when `√ū ≤ φ_open`, and the
    /// tilt term's weight is `c_tilt = λ_u N ū`. The online map also needs the evidence to
    /// land: at least `n_min` measurements within `r` of `q*` at the horizon's wave phases
    /// `[t + δ_m, t + N δ_m]`.
    fn gate_prediction(&self, map: &dyn TiltMap, q: [f64; 2], t_wave_secs: f64) -> GatePrediction {
        let cfg = &self.config;
        let gate = &cfg.gate;
        let (n, dt) = (cfg.mpc.horizon, cfg.mpc.dt_secs);
        let (phi_open_rad, period_rms) = self.phi_open(map, q);
        let window = [t_wave_secs + dt, t_wave_secs + dt * n as f64];
        let counted = map.samples_near(q, gate.sample_radius_m, window);
        let kappa = if counted.is_some() {
            gate.ucb_kappa
        } else {
            0.0
        };
        let (mut sum_ucb, mut max_ucb, mut max_tilt_ucb) = (0.0_f64, 0.0_f64, 0.0_f64);
        // A map of tilt alone answers `tilt_sq` with its value: no second query.
        let map_prices_more = map.prices_more_than_tilt();
        for k in 1..=n {
            let t = t_wave_secs + dt * k as f64;
            let sd = if kappa > 0.0 {
                map.variance(q, t).value.max(0.0).sqrt()
            } else {
                0.0
            };
            let value = map.eval(q, t).value;
            let u = value + kappa * sd;
            sum_ucb += u;
            // NaN propagates into the sum (checked below), not into the maxima.
            max_ucb = max_ucb.max(u);
            let tilt_sq = if map_prices_more {
                map.tilt_sq(q, t)
            } else {
                value
            };
            max_tilt_ucb = max_tilt_ucb.max(tilt_sq + kappa * sd);
        }
        // A failed query (non-finite) is no evidence: no latch, and a descent aborts.
        let evidence = sum_ucb.is_finite() && counted.is_none_or(|count| count >= gate.min_samples);
        GatePrediction {
            phi_open_rad,
            // The deck's rms tilt over a whole period at q* is above φ_open: the gate can
            // close (it is not a still deck, or a node line).
            can_close: period_rms > phi_open_rad,
            mean_ucb: if !sum_ucb.is_finite() {
                0.0
            } else if gate.statistic == GateStatistic::Max {
                max_ucb.max(0.0)
            } else {
                (sum_ucb / n as f64).max(0.0)
            },
            max_tilt_rad: if sum_ucb.is_finite() {
                max_tilt_ucb.sqrt().min(std::f64::consts::FRAC_PI_2)
            } else {
                std::f64::consts::FRAC_PI_2
            },
            lambda_u: cfg.lambda_u.unwrap_or_else(|| {
                strategy::lambda_u_star(cfg.weights.w[2], cfg.holding_height_m, n, phi_open_rad)
            }),
            evidence,
            kappa,
        }
    }

    /// MODEL.md §6's landing phase, one period: a descent aborts on a stale goal, the
    /// platform's "not possible", lost evidence or an unsafe touchdown
    /// ([`Self::touchdown_guard`]; the reason is returned and counted, and the goal lifted
    /// to the vehicle); an approach latches into the descent on a fresh "possible" within
    /// `ε_q` of the goal, at most `ε_q` below the holding altitude, within ⅛ of the pad's
    /// side of where its centre q* may be ([`Self::pad_offset_bound_m`]), with the map's
    /// evidence, while the gate is closed (or can never close), unless the multirotor gave
    /// up.
    fn abort_or_latch(
        &mut self,
        fresh: Option<&GoalMessage>,
        gate: &GatePrediction,
        measured: &[f64; MR_NX],
        now_secs: f64,
        q: [f64; 2],
        unsafe_touchdown: bool,
    ) -> Option<AbortReason> {
        let cfg = &self.config;
        let mut abort = None;
        match self.phase {
            LandingPhase::Descent => {
                if fresh.is_none() {
                    abort = Some(AbortReason::StaleGoal);
                } else if fresh.is_some_and(|m| !m.landing_possible) {
                    abort = Some(AbortReason::LandingNotPossible);
                } else if !gate.evidence {
                    abort = Some(AbortReason::MapUncertain);
                } else if unsafe_touchdown {
                    abort = Some(AbortReason::UnsafeTouchdown);
                }
            }
            LandingPhase::Approach => {
                let p = &measured[..3];
                let dist = ((p[0] - self.goal[0]).powi(2)
                    + (p[1] - self.goal[1]).powi(2)
                    + (p[2] - self.goal[2]).powi(2))
                .sqrt();
                // Latch only while the gate is closed (MODEL.md §6), unless it never closes:
                // then there is no window to wait for.
                let gate_closed = self.map.is_none() || gate.mean_ucb.sqrt() > gate.phi_open_rad;
                // From the holding altitude only: the tilt term times the descent there (its
                // landing function's slope vanishes below), and a vehicle still sinking after
                // an abort is not ready.
                let z_hold = self.deck_height_m + self.heave_crest_m() + self.hold_above_deck_m;
                // Over the pad: within ⅛ of its side of where its centre may be (a pad
                // tilting at 135°/s moves the deck 0.15 m/s there).
                let offset = self.pad_offset_bound_m([p[0], p[1]], q, now_secs, 0.0);
                if fresh.is_some_and(|m| m.landing_possible)
                    && dist <= cfg.epsilon_q_m
                    && p[2] >= z_hold - cfg.epsilon_q_m
                    && offset <= 0.125 * self.pad_side_m
                    && gate.evidence
                    && !self.map_contradicted
                    && (gate_closed || !gate.can_close)
                    && self.aborts.gave_up.is_none()
                {
                    self.phase = LandingPhase::Descent;
                }
            }
        }
        if let Some(reason) = abort {
            self.phase = LandingPhase::Approach;
            self.aborts.record(reason, now_secs);
            // The goal no lower than the vehicle: the approach's trust region then brakes
            // the descent at once instead of following the goal down.
            if measured[2].is_finite() {
                self.goal[2] = self.goal[2].max(measured[2]).min(self.goal_ub[2]);
            }
        }
        abort
    }

    /// The deck's measured heave, m (`multirotor.track_deck_heave`): the deck's height for
    /// the next periods is `z_d + heave_m` (the coupling altitude, the goal's lower bound,
    /// the landing function's `e_g`, the holding altitude). A non-finite value is ignored;
    /// the value is bounded to ±2 m.
    pub fn set_deck_heave(&mut self, heave_m: f64) {
        if heave_m.is_finite() {
            self.deck_heave_m = heave_m.clamp(-2.0, 2.0);
        }
    }

    /// The deck's measured tilt `φ_m = arccos(cos α cos β)`, rad (at sea, with the heave):
    /// the touchdown guard also bounds the tilt at contact by `φ_m + max(0, φ̇_m) τ`
    /// ([`MultirotorAgent::touchdown_guard`]). A non-finite value is ignored.
    pub fn set_deck_tilt(&mut self, tilt_rad: f64) {
        if tilt_rad.is_finite() {
            self.deck_tilt_rad = Some(tilt_rad.clamp(0.0, std::f64::consts::FRAC_PI_2));
        }
    }

    /// The deck's measured tilt `φ_m` and its rate over the last
    /// [`HEAVE_RATE_WINDOW_SECS`], `(φ_now − φ_first)/(t_now − t_first)`, rad and rad/s
    /// (`None` while the tilt is not measured; a rate of 0 before two measurements).
    fn measured_tilt(&self) -> Option<(f64, f64)> {
        let tilt = self.deck_tilt_rad?;
        let rate = match (self.heave_history.front(), self.heave_history.back()) {
            (Some(&(t0, _, a0)), Some(&(t1, _, a1))) if t1 > t0 && a0.is_finite() => {
                (a1 - a0) / (t1 - t0)
            }
            _ => 0.0,
        };
        Some((tilt, if rate.is_finite() { rate } else { 0.0 }))
    }

    /// The touchdown's limits (`[touchdown]`, MODEL.md §8) and the pad's largest tilt rate and
    /// range the touchdown guard uses ([`MultirotorAgent::touchdown_guard`]); the defaults'
    /// until set.
    pub fn set_touchdown_limits(&mut self, touchdown: &TouchdownConfig, pad: &TiltingPad) {
        self.touchdown = touchdown.clone();
        if pad.max_rate_rad_s.is_finite() && pad.max_rate_rad_s >= 0.0 {
            self.pad_rate_rad_s = pad.max_rate_rad_s;
        }
    }

    /// The deck's heave rate from its measured heave, m/s: the slope over the last
    /// [`HEAVE_RATE_WINDOW_SECS`], `(h_now − h_first)/(t_now − t_first)` (0 before two
    /// measurements, and off the sea, where the heave is not tracked and stays 0).
    fn heave_rate_m_s(&self) -> f64 {
        match (self.heave_history.front(), self.heave_history.back()) {
            (Some(&(t0, h0, _)), Some(&(t1, h1, _))) if t1 > t0 => (h1 - h0) / (t1 - t0),
            _ => 0.0,
        }
    }

    /// The deck's crest, m: the highest measured heave of the last
    /// [`HEAVE_CREST_WINDOW_SECS`] (0 off the sea). The approach holds its altitude above
    /// the crest, `z_d0 + max h + h_hold`, not above the heave now: a vehicle following
    /// the deck down into a trough cannot climb as fast as the deck rises after it.
    fn heave_crest_m(&self) -> f64 {
        self.crest_history
            .iter()
            .map(|&(_, h)| h)
            .fold(self.deck_heave_m, f64::max)
    }

    /// Notes the deck's heave at `now_secs` for [`Self::heave_rate_m_s`].
    fn note_heave(&mut self, now_secs: f64) {
        if !now_secs.is_finite() {
            return;
        }
        self.crest_history.push_back((now_secs, self.deck_heave_m));
        while self
            .crest_history
            .front()
            .is_some_and(|&(t, _)| now_secs - t > HEAVE_CREST_WINDOW_SECS + 1e-9)
        {
            self.crest_history.pop_front();
        }
        let tilt = self.deck_tilt_rad.unwrap_or(f64::NAN);
        self.heave_history
            .push_back((now_secs, self.deck_heave_m, tilt));
        while self
            .heave_history
            .front()
            .is_some_and(|&(t, _, _)| now_secs - t > HEAVE_RATE_WINDOW_SECS + 1e-9)
        {
            self.heave_history.pop_front();
        }
    }

    /// The touchdown guard: whether the last plan, made at `t_p`, meets the deck unsafely
    /// within [`GUARD_LOOKAHEAD_SECS`]. Where the pad's centre will be is known only from
    /// the platform's goal q* ([`Self::pad_offset_bound_m`]), so a stage `k` of the plan may
    /// be `r_k` off the centre, where a deck tilted by `φ̄` (the map's largest predicted
    /// tilt; 0 without a map) is up to `r_k sin φ̄` higher, and a heaving deck rising at
    /// `ż⁺ = max(0, ż)` ([`Self::heave_rate_m_s`]) `ż⁺ (t_k − t)` higher. The first
    /// stage with the feet at or below that,
    /// `z_k − l_f ≤ z_d + ż⁺ (t_k − t) + min(r_k, ½ s) sin φ̄`, is the predicted contact.
    /// A pad tilting at its largest rate `ω_max` moves the deck there by `ω_max r_k`, so the
    /// contact is unsafe if `−v_z,k + ω_max r_k + ż⁺ > GUARD_SPEED_FRACTION · v_td`, if
    /// `r_k > ¼ s` (half way to the
    /// pad's edge), or (with a map) if the map's bound on the squared tilt at q* at stage
    /// `k` or `k + 1`, `u_j = f_tilt(q*, t_j) + κ σ_j`, exceeds
    /// `(GUARD_FRICTION_FRACTION · atan μ_s)²` or is not finite.
    fn touchdown_guard(
        &self,
        gate: &GatePrediction,
        q: [f64; 2],
        [now_secs, t_wave_secs]: [f64; 2],
        z_d: f64,
    ) -> Option<GuardTrip> {
        let states = &self.plan.states;
        let stages = states.len() / MR_NX;
        let l_f = self.config.feet_offset_m;
        let dt = self.config.mpc.dt_secs;
        let rise = gate
            .max_tilt_rad
            .clamp(0.0, std::f64::consts::FRAC_PI_2)
            .sin();
        let heave_rate = self.heave_rate_m_s().max(0.0);
        let ahead_of = |k: usize| self.plan.t0_secs + dt * k as f64 - now_secs;
        let offset_of = |k: usize| {
            let p = &states[k * MR_NX..k * MR_NX + 2];
            self.pad_offset_bound_m([p[0], p[1]], q, now_secs, ahead_of(k))
        };
        let half_side = 0.5 * self.pad_side_m;
        let k = (1..stages).find(|&k| {
            let deck = z_d + heave_rate * ahead_of(k).max(0.0);
            states[k * MR_NX + 2] - l_f <= deck + offset_of(k).min(half_side) * rise
        })?;
        if ahead_of(k) > GUARD_LOOKAHEAD_SECS {
            return None;
        }
        let r = offset_of(k);
        let speed = -states[k * MR_NX + 5] + self.pad_rate_rad_s * r + heave_rate;
        let fast = speed.is_nan() || speed > GUARD_SPEED_FRACTION * self.touchdown.max_speed_m_s;
        if fast || r.is_nan() || r > 0.5 * half_side {
            tracing::debug!(
                t = now_secs,
                speed,
                r,
                "touchdown guard: too fast or off the pad"
            );
            return Some(GuardTrip::FastOrOff);
        }
        let map = self.map.as_ref()?;
        let limit_rad = GUARD_FRICTION_FRACTION * self.touchdown.friction.atan();
        let limit = limit_rad.powi(2);
        let map_prices_more = map.prices_more_than_tilt();
        let steep = (k..=(k + 1).min(stages - 1)).any(|j| {
            let t = t_wave_secs + ahead_of(j);
            let tilt_sq = if map_prices_more {
                map.tilt_sq(q, t)
            } else {
                map.eval(q, t).value
            };
            let sd = if gate.kappa > 0.0 {
                map.variance(q, t).value.max(0.0).sqrt()
            } else {
                0.0
            };
            let u = tilt_sq + gate.kappa * sd;
            u.is_nan() || u > limit
        });
        if steep {
            tracing::debug!(t = now_secs, "touchdown guard: too steep");
            return Some(GuardTrip::MapSteep);
        }
        // What the vehicle measures of the deck now, carried on at its rate to the contact.
        let measured_steep = self.measured_tilt().is_some_and(|(tilt, rate)| {
            let at_contact = tilt + rate.max(0.0) * ahead_of(k).max(0.0);
            at_contact.is_nan() || at_contact > limit_rad
        });
        if measured_steep {
            tracing::debug!(t = now_secs, "touchdown guard: the measured deck too steep");
        }
        measured_steep.then_some(GuardTrip::MeasuredSteep)
    }

    /// Whether a descent aborts for an unsafe touchdown ([`Self::touchdown_guard`]; never
    /// outside a descent). The deck measured steeper than the map's bound allows
    /// ([`GuardTrip::MeasuredSteep`]) means the map is wrong here: its gate does not open
    /// again on the same map.
    fn guard_descent(
        &mut self,
        gate: &GatePrediction,
        q: [f64; 2],
        clocks: [f64; 2],
        z_d: f64,
    ) -> bool {
        if self.phase != LandingPhase::Descent {
            return false;
        }
        let trip = self.touchdown_guard(gate, q, clocks, z_d);
        self.map_contradicted |= trip == Some(GuardTrip::MeasuredSteep);
        trip.is_some()
    }

    /// How far from the pad's centre a point `p` may be at `ahead` s from `now_secs`, m:
    /// the centre is known only as the platform's goal q*, `a` old and moving at up to
    /// `|q̇*|` (the largest speed of its goals over the `a` before the newest,
    /// [`PeerGoal::peak_goal_speed_m_s`]), so `r = |p − q*| + |q̇*| (a + ahead)`.
    fn pad_offset_bound_m(&self, p: [f64; 2], q: [f64; 2], now_secs: f64, ahead: f64) -> f64 {
        let age = self.peer.age_secs(now_secs).unwrap_or(0.0);
        let speed = self.peer.peak_goal_speed_m_s(age);
        (p[0] - q[0]).hypot(p[1] - q[1]) + speed * (age + ahead.max(0.0))
    }

    /// One period at trial time `now_secs` with the wave clock `t_wave_secs` and the
    /// measured state.
    pub fn step(
        &mut self,
        now_secs: f64,
        t_wave_secs: f64,
        measured: &[f64; MR_NX],
    ) -> MultirotorDecision {
        let (fresh, platform_goal) = self.peer_goal(now_secs);
        self.note_heave(now_secs);
        let cfg = &self.config;
        let z_d = self.deck_height_m + self.deck_heave_m;

        // The map's prediction at the landing location over the horizon.
        let n = cfg.mpc.horizon;
        let gate = self
            .map
            .as_ref()
            .map_or_else(GatePrediction::default, |map| {
                self.gate_prediction(map.as_ref(), platform_goal, t_wave_secs)
            });
        let (phi_open, mean_f, lambda_u) = (gate.phi_open_rad, gate.mean_ucb, gate.lambda_u);
        let predicted_rms = mean_f.sqrt();

        // MODEL.md §6: abort, or latch.
        self.hold_above_deck_m = self.holding_altitude_m(gate.max_tilt_rad);
        let unsafe_touchdown =
            self.guard_descent(&gate, platform_goal, [now_secs, t_wave_secs], z_d);
        let mut abort = self.abort_or_latch(
            fresh.as_ref(),
            &gate,
            measured,
            now_secs,
            platform_goal,
            unsafe_touchdown,
        );

        let descending = self.phase == LandingPhase::Descent;
        let param = Param {
            platform_goal,
            coupling_altitude_m: if descending {
                z_d
            } else {
                self.deck_height_m + self.heave_crest_m() + self.hold_above_deck_m
            },
            tilt_weight: if descending {
                lambda_u * mean_f * n as f64
            } else {
                0.0
            },
            deck_height_m: z_d,
        }
        .to_array();

        let (lb, ub) = self.goal_box(descending, z_d);
        let mut x0 = *measured;
        clamp_into(&mut x0, &self.state_lb, &self.state_ub);
        if std::mem::take(&mut self.capture) && x0.iter().all(|v| v.is_finite()) {
            let inst = self.instance_of(now_secs, t_wave_secs, &x0, &param, lambda_u, lb, ub);
            self.captured = Some(Box::new(inst));
        }

        let outcome =
            self.solver
                .set_global_bounds(&lb, &ub)
                .and_then(|()| match self.config.mpc.mode {
                    SolveMode::Rti => self.solver.solve_rti(&x0, &param),
                    SolveMode::Converged => self.solver.solve(&x0, &param),
                });
        let mut predicted_positions = Vec::new();
        let mut source = CommandSource::Solver;
        let input: [f64; MR_NU] = match outcome {
            Ok(sol)
                if usable(sol.status)
                    && sol
                        .u
                        .iter()
                        .chain(&sol.p)
                        .chain(&sol.x)
                        .all(|v| v.is_finite()) =>
            {
                self.stats.times_secs.push(sol.solve_time.as_secs_f64());
                self.stats.sqp_iterations += sol.iterations as u64;
                self.stats.qp_iterations += sol.qp_iterations as u64;
                self.goal.copy_from_slice(&sol.p);
                self.warm = true;
                self.plan.t0_secs = now_secs;
                self.plan.inputs.clone_from(&sol.u);
                self.plan.states.clone_from(&sol.x);
                predicted_positions = sol
                    .x
                    .chunks_exact(MR_NX)
                    .map(|x| [x[0], x[1], x[2]])
                    .collect();
                let u = sol.input(0);
                [u[0], u[1], u[2]]
            }
            other => {
                match &other {
                    Ok(sol) => tracing::debug!(
                        t = now_secs,
                        status = ?sol.status,
                        kkt = sol.kkt_residual,
                        "multirotor solve failed"
                    ),
                    Err(e) => tracing::debug!(t = now_secs, error = %e, "multirotor solve failed"),
                }
                if let Ok(sol) = other {
                    self.stats.times_secs.push(sol.solve_time.as_secs_f64());
                }
                self.stats.failures += 1;
                self.solver.reset();
                self.warm = false;
                if self.phase == LandingPhase::Descent {
                    self.phase = LandingPhase::Approach;
                    self.aborts.record(AbortReason::SolverFailure, now_secs);
                    abort = Some(AbortReason::SolverFailure);
                }
                if let Some(u) = self.plan.input_at(now_secs, self.config.mpc.dt_secs, MR_NU) {
                    source = CommandSource::PreviousPlan;
                    self.stats.fallback_plan += 1;
                    [u[0], u[1], u[2]]
                } else {
                    source = CommandSource::SafeAction;
                    self.stats.fallback_safe += 1;
                    self.hold_holding_height(measured)
                }
            }
        };
        self.seq += 1;
        MultirotorDecision {
            input,
            message: GoalMessage {
                sender: AgentKind::Multirotor,
                seq: self.seq,
                stamp_secs: now_secs,
                goal: self.goal,
                landing_possible: false,
            },
            phase: self.phase,
            source,
            abort,
            predicted_positions,
            phi_open_rad: phi_open,
            predicted_rms_tilt_rad: predicted_rms,
        }
    }

    /// The goal's box for this solve: the arena, and the goal altitude's trust region
    /// (MODEL.md §6 step 3) `|g_z − g_z,prev| ≤ Δz_g` above the deck's floor; during a descent
    /// with `gate.cap_at_holding`, no higher than the holding altitude above the deck `z_d`.
    fn goal_box(&self, descending: bool, z_d: f64) -> ([f64; 3], [f64; 3]) {
        let cfg = &self.config;
        let mut lb = self.goal_lb;
        let mut ub = self.goal_ub;
        lb[2] = (self.goal[2] - cfg.goal_step_m).max(self.goal_lb[2] + self.deck_heave_m);
        let mut top = self.goal_ub[2];
        if descending && cfg.gate.cap_at_holding {
            // The gate holds the goal at the holding altitude, never above it (issue 21).
            top = top.min(z_d + self.hold_above_deck_m);
        }
        ub[2] = (self.goal[2] + cfg.goal_step_m).min(top).max(lb[2]);
        (lb, ub)
    }

    /// The platform's goal message if fresh, and its goal `[x, y]` (the newest one
    /// received, stale or not; the own goal before any), after noting the inbox's newest
    /// message ([`crate::freshness`]). Counts stale periods.
    fn peer_goal(&mut self, now_secs: f64) -> (Option<GoalMessage>, [f64; 2]) {
        let cfg = &self.config;
        let limits = cfg.freshness_limits();
        self.peer.observe(self.inbox.latest(), now_secs);
        let fresh = self.peer.fresh(now_secs, &limits).copied();
        if fresh.is_none() {
            self.stale_periods += 1;
        }
        let goal = self.peer.goal_xy().unwrap_or([self.goal[0], self.goal[1]]);
        (fresh, goal)
    }

    /// The holding altitude above the deck centre while the multirotor approaches, m, for
    /// this vehicle and pad: [`landing::holding_altitude_m`]
    /// (docs/DECISIONS.md, "Holding clear of a steep deck").
    #[must_use]
    pub fn holding_altitude_m(&self, max_tilt_rad: f64) -> f64 {
        let cfg = &self.config;
        landing::holding_altitude_m(
            cfg.holding_height_m,
            cfg.feet_offset_m,
            cfg.deck_clearance_m,
            self.pad_side_m,
            max_tilt_rad,
        )
    }

    /// The holding altitude above the deck centre of the last period, m: the last value of
    /// [`MultirotorAgent::holding_altitude_m`] at the gate's predicted largest tilt (before
    /// the first step, `h_d +` [`landing::HOLDING_MARGIN_M`]). The safe action holds the deck
    /// centre's height plus the deck's recent heave crest plus this.
    #[must_use]
    pub fn hold_above_deck_m(&self) -> f64 {
        self.hold_above_deck_m
    }

    /// The safe action: level the attitude, damp the horizontal velocity, and hold the
    /// holding altitude ([`MultirotorAgent::holding_altitude_m`], as last computed) above
    /// the deck by a PD law on the thrust,
    /// `T = g + 4 (z_h − z) − 3 v_z`, `θ_c = −0.3 v_x`, `φ_c = 0.3 v_y` (clamped to the limits).
    fn hold_holding_height(&self, x: &[f64; MR_NX]) -> [f64; MR_NU] {
        let z_hold = self.deck_height_m + self.heave_crest_m() + self.hold_above_deck_m;
        safe_altitude_input(&self.config.model, x, z_hold, 0.0)
    }
}

/// The safe action's control law (the agent's fallback, and the hardware abort and
/// take-off paths): level the attitude, damp the horizontal velocity, and track the
/// altitude `z_ref` (m) with the vertical speed `vz_ref` (m/s) by a PD law on the thrust,
/// `T = g + 4 (z_ref − z) + 3 (vz_ref − v_z)`, `θ_c = −0.3 v_x`, `φ_c = 0.3 v_y`, each
/// clamped to the model's input limits (MODEL.md §2.1).
#[must_use]
pub fn safe_altitude_input(
    model: &crate::models::Multirotor,
    x: &[f64; MR_NX],
    z_ref: f64,
    vz_ref: f64,
) -> [f64; MR_NU] {
    safe_hold_input(model, x, None, [z_ref, vz_ref, 0.0])
}

/// [`safe_altitude_input`] with a vertical reference `[z_ref, vz_ref, az_ref]` (m, m/s,
/// m/s²; the acceleration is fed forward: `T = g + az_ref + 4 (z_ref − z) + 3 (vz_ref −
/// v_z)`), that also holds a horizontal position `xy_ref` (m) when given:
/// `θ_c = 0.3 (x_ref − x) − 0.3 v_x`, `φ_c = −0.3 (y_ref − y) + 0.3 v_y` (with
/// `v̇x ≈ g θ`, `v̇y ≈ −g φ` about hover this is `ë = −2.94 e − 2.94 ė` per axis:
/// ω_n = 1.7 rad/s, ζ = 0.86, slower than the attitude response), then clamped.
#[must_use]
pub fn safe_hold_input(
    model: &crate::models::Multirotor,
    x: &[f64; MR_NX],
    xy_ref: Option<[f64; 2]>,
    vertical: [f64; 3],
) -> [f64; MR_NU] {
    let [z_ref, vz_ref, az_ref] = vertical;
    let t = (model.gravity + az_ref + 4.0 * (z_ref - x[2]) + 3.0 * (vz_ref - x[5]))
        .clamp(model.thrust_range[0], model.thrust_range[1]);
    let c = model.max_tilt_cmd_rad;
    let (ex, ey) = xy_ref.map_or((0.0, 0.0), |r| (r[0] - x[0], r[1] - x[1]));
    [
        (-0.3 * ey + 0.3 * x[4]).clamp(-c, c),
        (0.3 * ex - 0.3 * x[3]).clamp(-c, c),
        t,
    ]
}

/// What the platform decided in one period.
#[derive(Debug, Clone)]
pub struct PlatformDecision {
    /// Command to hold until the next period: `[v, ω]` on the unicycle, `[X, N]` on the
    /// vessel.
    pub input: [f64; CARRIER_NU],
    /// Its goal message (with "landing possible").
    pub message: GoalMessage,
    /// Where the command came from.
    pub source: CommandSource,
    /// The predicted positions `q_0..q_N` of this solve.
    pub predicted_positions: Vec<[f64; 2]>,
}

/// The platform's solver on its carrier.
#[derive(Debug)]
enum CarrierSolver {
    /// MODEL.md §2.2's unicycle.
    Unicycle(Box<Solver<AutoDiff<PlatformOcp, { platform::NZ }>>>),
    /// The surface vessel (issue 21).
    Usv(Box<Solver<AutoDiff<UsvPlatformOcp, { usv_platform::NZ }>>>),
}

impl CarrierSolver {
    /// One solve from `x0` toward the multirotor's goal `target`.
    fn solve(
        &mut self,
        mode: SolveMode,
        x0: &[f64],
        target: &[f64; 2],
    ) -> Result<&solver::Solution, SolveError> {
        match (self, mode) {
            (Self::Unicycle(s), SolveMode::Rti) => s.solve_rti(x0, target),
            (Self::Unicycle(s), SolveMode::Converged) => s.solve(x0, target),
            (Self::Usv(s), SolveMode::Rti) => s.solve_rti(x0, target),
            (Self::Usv(s), SolveMode::Converged) => s.solve(x0, target),
        }
    }

    fn reset(&mut self) {
        match self {
            Self::Unicycle(s) => s.reset(),
            Self::Usv(s) => s.reset(),
        }
    }

    /// The carrier's state width.
    fn nx(&self) -> usize {
        match self {
            Self::Unicycle(_) => UC_NX,
            Self::Usv(_) => crate::models::usv::NX,
        }
    }
}

/// The platform's OCP on `model` with `weights` and the agent's map, λ and goal box.
fn platform_ocp<C: Carrier>(
    model: C,
    weights: PlatformWeights,
    config: &PlatformConfig,
    map: Option<Rc<dyn TiltMap>>,
    (lambda_w, lambda_v): (f64, f64),
    (goal_lb, goal_ub): ([f64; 2], [f64; 2]),
) -> CarrierOcp<C> {
    CarrierOcp {
        model,
        horizon: config.mpc.horizon,
        dt_secs: config.mpc.dt_secs,
        weights,
        map,
        lambda_w,
        lambda_v,
        n_w: config.n_w,
        goal_lb,
        goal_ub,
        heading: None,
    }
}

/// The platform agent, on the unicycle or the surface vessel (`platform.carrier`).
#[derive(Debug)]
pub struct PlatformAgent {
    config: PlatformConfig,
    limits: FreshnessLimits,
    peer: PeerGoal,
    possible: bool,
    solver: CarrierSolver,
    state_lb: Vec<f64>,
    state_ub: Vec<f64>,
    inbox: GoalInbox,
    goal: [f64; 2],
    seq: u64,
    plan: Plan,
    stats: SolveStats,
    lambda_w: f64,
    lambda_v: f64,
    lambda_h: f64,
    /// With the heading term: the plan's turn over the horizon, `|ψ_N − ψ_0|`, rad.
    planned_turn_rad: f64,
    warm: bool,
    /// The wave clock of the capture requested for the next step.
    capture: Option<f64>,
    captured: Option<Box<OcpInstance>>,
}

impl PlatformAgent {
    /// Builds the agent; the map weights are the configured ones or the λ* (MODEL.md §7)
    /// for `strategy` derived from `weights_map` (default: `map`), and with `data_box` the
    /// goal is kept inside it. The multirotor's goals are judged fresh by `limits`
    /// ([`crate::freshness`]).
    ///
    /// # Errors
    /// A solver set-up error.
    pub fn new(
        config: &PlatformConfig,
        strategy: Strategy,
        limits: FreshnessLimits,
        map: Option<Rc<dyn TiltMap>>,
        weights_map: Option<Rc<dyn TiltMap>>,
        data_box: Option<([f64; 2], [f64; 2])>,
    ) -> Result<Self, SolveError> {
        let a = config.arena_half_width_m();
        let mut goal_lb = [-a, -a];
        let mut goal_ub = [a, a];
        if let Some((lo, hi)) = data_box
            && config.goal_in_data_box
        {
            for i in 0..2 {
                goal_lb[i] = lo[i].max(-a);
                goal_ub[i] = hi[i].min(a).max(goal_lb[i]);
            }
        }
        let map = if strategy.platform_uses_map() {
            map
        } else {
            None
        };
        let w_s = config.weights.w[0].max(config.weights.w[1]);
        let (mut lambda_w, mut lambda_v) = (0.0, 0.0);
        if let Some(m) = weights_map.as_ref().or(map.as_ref())
            && strategy.platform_uses_map()
        {
            lambda_w = config.lambda_w.unwrap_or_else(|| {
                if strategy.uses_gp() {
                    strategy::lambda_w_star_gp(m.as_ref(), goal_lb, goal_ub, w_s, config.n_w)
                } else {
                    strategy::lambda_w_star_oracle(m.as_ref(), a, w_s, config.n_w)
                }
            });
            if strategy.uses_variance() {
                lambda_v = config.lambda_v.unwrap_or_else(|| {
                    strategy::lambda_v_star(m.as_ref(), goal_lb, goal_ub, lambda_w, config.n_w)
                });
            }
        }
        let settings = settings_for(
            config.mpc.mode,
            HessianMode::Exact,
            config.mpc.max_iter,
            config.mpc.tol,
        );
        let lambdas = (lambda_w, lambda_v);
        let goal_box = (goal_lb, goal_ub);
        let (solver, (state_lb, state_ub)) = match config.carrier {
            CarrierKind::Unicycle => {
                let w = config.weights.clone();
                let ocp = platform_ocp(config.model.clone(), w, config, map, lambdas, goal_box);
                let (bounds, state_box) = (ocp.bounds(), ocp.model.state_box());
                let s = Solver::new(AutoDiff::new(ocp)?, &bounds, settings)?;
                (CarrierSolver::Unicycle(Box::new(s)), state_box)
            }
            CarrierKind::Usv => {
                let u = &config.usv;
                let w = u.weights.clone().into();
                let ocp = platform_ocp(u.model.clone(), w, config, map, lambdas, goal_box);
                let (bounds, state_box) = (ocp.bounds(), ocp.model.state_box());
                // Gauss-Newton then exact, with the inertia checked throughout: the map's
                // curvature is indefinite where it bends down (docs/DECISIONS.md, "The
                // vessel as the carrier").
                let settings = Settings {
                    hessian: HessianMode::Hybrid,
                    gauss_newton_inertia_check: true,
                    ..settings
                };
                let s = Solver::new(AutoDiff::new(ocp)?, &bounds, settings)?;
                (CarrierSolver::Usv(Box::new(s)), state_box)
            }
        };
        let goal = [
            config.start[0].clamp(goal_lb[0], goal_ub[0]),
            config.start[1].clamp(goal_lb[1], goal_ub[1]),
        ];
        Ok(Self {
            config: config.clone(),
            limits,
            peer: PeerGoal::default(),
            possible: false,
            solver,
            state_lb,
            state_ub,
            inbox: GoalInbox::new(AgentKind::Multirotor, a, config.deck_height_m),
            goal,
            seq: 0,
            plan: Plan::default(),
            stats: SolveStats::default(),
            lambda_w,
            lambda_v,
            lambda_h: 0.0,
            planned_turn_rad: 0.0,
            warm: false,
            capture: None,
            captured: None,
        })
    }

    /// Asks the next [`Self::step`] to record its OCP as an instance file (MODEL.md §10);
    /// `t_wave_secs` is the wave clock at that step (informational: the platform's OCP
    /// averages the map over a whole period). On the unicycle only: MODEL.md §10's format has
    /// no vessel, and `dmpc-cli export-ocp` refuses `carrier = "usv"` for the platform.
    pub fn capture_next_solve(&mut self, t_wave_secs: f64) {
        self.capture = Some(t_wave_secs);
    }

    /// The OCP recorded by the last step after [`Self::capture_next_solve`].
    pub fn take_captured(&mut self) -> Option<OcpInstance> {
        self.captured.take().map(|b| *b)
    }

    fn instance_of(
        &mut self,
        now_secs: f64,
        t_wave_secs: f64,
        x0: &[f64; UC_NX],
        target: [f64; 2],
    ) -> Option<OcpInstance> {
        let CarrierSolver::Unicycle(solver) = &mut self.solver else {
            return None;
        };
        let ocp = solver.functions_mut().model().clone();
        let bounds = ocp.bounds();
        let prev = solver.solution();
        let guess = instance::solver_start(
            self.warm
                .then_some((prev.x.as_slice(), prev.u.as_slice(), prev.p.as_slice())),
            x0,
            &bounds,
            ocp.horizon,
        );
        let settings = solver.settings();
        Some(OcpInstance {
            format: instance::INSTANCE_FORMAT.into(),
            version: instance::INSTANCE_VERSION,
            agent: AgentKind::Platform,
            source: None,
            t0_secs: now_secs,
            t_wave_secs,
            horizon: ocp.horizon,
            dt_secs: ocp.dt_secs,
            x0: x0.to_vec(),
            multirotor: None,
            platform: Some(instance::PlatformSpec {
                model: instance::PlatformModelSpec {
                    max_speed: ocp.model.max_speed,
                    max_turn_rate: ocp.model.max_turn_rate,
                    arena_half_width: ocp.model.arena_half_width,
                    mass_kg: ocp.model.mass_kg,
                },
                weights: instance::PlatformWeightsSpec {
                    q: ocp.weights.q,
                    r: ocp.weights.r,
                    w: ocp.weights.w,
                },
                lambda_w: ocp.lambda_w,
                lambda_v: ocp.lambda_v,
                n_w: ocp.n_w,
                goal_lb: ocp.goal_lb,
                goal_ub: ocp.goal_ub,
                multirotor_goal: target,
            }),
            map: ocp.map.as_ref().and_then(|m| m.spec()),
            initial_guess: Some(guess),
            solver: Some(instance::SolverSpec {
                hessian: settings.hessian.into(),
                mode: self.config.mpc.mode,
                tol: settings.tol,
                max_iter: self.config.mpc.max_iter,
            }),
        })
    }

    /// "Landing possible" (MODEL.md §6) with hysteresis: set when the multirotor's goal is
    /// fresh and `|q − g^s| ≤ ε_p`, then held while it stays fresh and `|q − g^s| ≤
    /// ε_p,hold` (`platform.epsilon_p_hold_m ≥ ε_p`), so a platform settling at its
    /// goal does not withdraw the flag for a few centimetres (over a slow link the
    /// multirotor only learns of it a latency later, and aborts its descent).
    ///
    /// At sea with the heading term the vessel must also lie as its plan wants: the plan
    /// turns it by at most [`HEADING_SETTLED_RAD`] over the horizon (held while at most
    /// twice that), so the multirotor does not descend onto a deck still turning toward its
    /// quiet heading.
    fn landing_possible(&mut self, fresh: bool, dist_m: f64) -> bool {
        let (margin, turn) = if self.possible {
            (self.config.epsilon_p_hold_m, 2.0 * HEADING_SETTLED_RAD)
        } else {
            (self.config.epsilon_p_m, HEADING_SETTLED_RAD)
        };
        let settled = self.lambda_h == 0.0 || self.planned_turn_rad <= turn;
        self.possible = fresh && dist_m <= margin && settled;
        self.possible
    }

    /// The map weights in use `(λ_w, λ_v)`.
    #[must_use]
    pub fn lambdas(&self) -> (f64, f64) {
        (self.lambda_w, self.lambda_v)
    }

    /// Gives the vessel's OCP the heading term `(λ_h/N) Σ_k f̂(ψ_k)` of `map` (at sea);
    /// returns whether it took it (the unicycle does not: it stands in for a vessel only in
    /// pose, and MODEL.md §10's instance has no heading term).
    pub fn set_heading_map(&mut self, map: Rc<HeadingMap>, lambda_h: f64) -> bool {
        let CarrierSolver::Usv(solver) = &mut self.solver else {
            return false;
        };
        solver.functions_mut().model_mut().heading = Some(HeadingTerm {
            map,
            lambda: lambda_h,
        });
        self.lambda_h = lambda_h;
        true
    }

    /// `λ_h` of the heading term in use (0 without one).
    #[must_use]
    pub fn lambda_h(&self) -> f64 {
        self.lambda_h
    }

    /// The lowest multirotor goal the inbox takes, m (default: the deck's height; at sea
    /// the deck's height less its heave envelope).
    pub fn set_min_goal_altitude_m(&mut self, min_altitude_m: f64) {
        self.inbox.set_min_altitude_m(min_altitude_m);
    }

    /// Forgets the other agent's last goal: it was lost (nothing stale is acted on) or
    /// it restarted (its numbers start again, and its next goals are taken whatever the
    /// last accepted sequence number was).
    pub fn forget_peer_goal(&mut self) {
        self.inbox.reset();
    }

    /// Offers a received message to the inbox (rejected ones are counted there).
    ///
    /// # Errors
    /// Why the inbox rejected it ([`Rejection`]).
    pub fn receive(&mut self, msg: &GoalMessage) -> Result<(), Rejection> {
        self.inbox.offer(msg)
    }

    /// The inbox (counters of rejected messages).
    #[must_use]
    pub fn inbox(&self) -> &GoalInbox {
        &self.inbox
    }

    /// Solve statistics.
    #[must_use]
    pub fn stats(&self) -> &SolveStats {
        &self.stats
    }

    /// The current goal `g^s`.
    #[must_use]
    pub fn goal(&self) -> [f64; 2] {
        self.goal
    }

    /// The carrier's state width: the measurement [`Self::step`] takes.
    #[must_use]
    pub fn state_width(&self) -> usize {
        self.solver.nx()
    }

    /// One period at `now_secs` with the measured carrier state: `[px, py, ψ]` on the
    /// unicycle, `[x_n, y_n, ψ, u, v, r]` on the vessel. A measurement of the wrong width
    /// counts as a failed solve (the fallback acts).
    pub fn step(&mut self, now_secs: f64, measured: &[f64]) -> PlatformDecision {
        self.peer.observe(self.inbox.latest(), now_secs);
        let fresh = self.peer.fresh(now_secs, &self.limits).copied();
        let target = self.peer.goal_xy().unwrap_or(self.goal);
        let nx = self.solver.nx();
        let mut x0 = measured.to_vec();
        x0.resize(nx, f64::NAN);
        clamp_into(&mut x0, &self.state_lb, &self.state_ub);
        if let Some(t_wave) = self.capture.take()
            && x0.iter().all(|v| v.is_finite())
            && let Ok(x0_uc) = <[f64; UC_NX]>::try_from(x0.as_slice())
        {
            self.captured = self
                .instance_of(now_secs, t_wave, &x0_uc, target)
                .map(Box::new);
        }
        let outcome = if measured.len() == nx {
            self.solver.solve(self.config.mpc.mode, &x0, &target)
        } else {
            Err(SolveError::Problem(solver::ProblemError::Dimension {
                what: "platform measurement",
                expected: nx,
                got: measured.len(),
            }))
        };
        let mut source = CommandSource::Solver;
        let mut predicted_positions = Vec::new();
        let input = match outcome {
            Ok(sol)
                if usable(sol.status)
                    && sol
                        .u
                        .iter()
                        .chain(&sol.p)
                        .chain(&sol.x)
                        .all(|v| v.is_finite()) =>
            {
                self.stats.times_secs.push(sol.solve_time.as_secs_f64());
                self.stats.sqp_iterations += sol.iterations as u64;
                self.stats.qp_iterations += sol.qp_iterations as u64;
                self.goal.copy_from_slice(&sol.p);
                self.warm = true;
                self.plan.t0_secs = now_secs;
                self.plan.inputs.clone_from(&sol.u);
                self.plan.states.clone_from(&sol.x);
                predicted_positions = sol.x.chunks_exact(nx).map(|x| [x[0], x[1]]).collect();
                let n = sol.x.len() / nx - 1;
                self.planned_turn_rad = (sol.state(n)[2] - sol.state(0)[2]).abs();
                let u = sol.input(0);
                [u[0], u[1]]
            }
            other => {
                match &other {
                    Ok(sol) => tracing::debug!(
                        t = now_secs,
                        status = ?sol.status,
                        kkt = sol.kkt_residual,
                        "platform solve failed"
                    ),
                    Err(e) => tracing::debug!(t = now_secs, error = %e, "platform solve failed"),
                }
                if let Ok(sol) = other {
                    self.stats.times_secs.push(sol.solve_time.as_secs_f64());
                }
                self.stats.failures += 1;
                self.solver.reset();
                self.warm = false;
                if let Some(u) = self
                    .plan
                    .input_at(now_secs, self.config.mpc.dt_secs, CARRIER_NU)
                {
                    source = CommandSource::PreviousPlan;
                    self.stats.fallback_plan += 1;
                    [u[0], u[1]]
                } else {
                    source = CommandSource::SafeAction;
                    self.stats.fallback_safe += 1;
                    [0.0, 0.0]
                }
            }
        };
        let dist = (measured[0] - self.goal[0]).hypot(measured[1] - self.goal[1]);
        self.seq += 1;
        PlatformDecision {
            input,
            message: GoalMessage {
                sender: AgentKind::Platform,
                seq: self.seq,
                stamp_secs: now_secs,
                goal: [self.goal[0], self.goal[1], self.config.deck_height_m],
                landing_possible: self.landing_possible(fresh.is_some(), dist),
            },
            source,
            predicted_positions,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tilt::WaveModel;

    const HOVER: [f64; MR_NX] = [0.0, 0.0, 1.3, 0.0, 0.0, 0.0, 0.0, 0.0];

    fn platform_msg(seq: u64, t: f64, landing_possible: bool) -> GoalMessage {
        GoalMessage {
            sender: AgentKind::Platform,
            seq,
            stamp_secs: t,
            goal: [0.0, 0.0, 1.0],
            landing_possible,
        }
    }

    fn agent(strategy: Strategy) -> MultirotorAgent {
        let map: Rc<dyn TiltMap> = Rc::new(WaveModel::harsh());
        MultirotorAgent::new(
            &MultirotorConfig::default(),
            strategy,
            1.0,
            0.5,
            1.5,
            Some(map),
        )
        .unwrap()
    }

    #[test]
    fn the_holding_altitude_clears_the_steepest_edge_of_the_deck() {
        // Defaults: h_d = 0.16, l_f = 0.03, c_d = 0.1, a 0.5 m pad.
        let a = agent(Strategy::Proposed);
        let hold = |deg: f64| a.holding_altitude_m(f64::to_radians(deg));
        // A level or mildly tilted deck: MODEL.md §6's h_d + 0.02.
        assert!((hold(0.0) - 0.18).abs() < 1e-15);
        assert!((hold(11.0) - 0.18).abs() < 1e-15);
        // The switch at asin(2 (0.18 − 0.03 − 0.1) / 0.5) = asin(0.2) = 11.537°.
        let switch = 0.2_f64.asin().to_degrees();
        assert!((hold(switch) - 0.18).abs() < 1e-12);
        // 30°: the edge rises 0.25 sin 30° = 0.125 m; feet 0.03 below, 0.1 m clear.
        assert!((hold(30.0) - 0.255).abs() < 1e-12, "{}", hold(30.0));
        // 90° and beyond (a failed query's π/2): the whole half side.
        assert!((hold(90.0) - 0.38).abs() < 1e-12);
        assert!((hold(120.0) - 0.38).abs() < 1e-12);
        // The safe action holds it: on the map's steep deck the approach's altitude is
        // raised, and the fallback climbs toward the raised altitude.
        let mut b = agent(Strategy::Proposed);
        let mut hi = 0.0_f64;
        for k in 0..250 {
            let t = 0.02 * f64::from(k);
            b.step(t, t, &HOVER);
            hi = hi.max(b.hold_above_deck_m);
        }
        // The harsh wave at the origin reaches well past 11.5°.
        assert!(hi > 0.2, "{hi}");
    }

    #[test]
    fn landing_is_allowed_only_on_a_fresh_flag_near_the_goal_and_latches() {
        let mut a = agent(Strategy::Cooperative);
        // No message: approach.
        assert_eq!(a.step(0.0, 0.0, &HOVER).phase, LandingPhase::Approach);
        // The flag, but 1.6 s old on arrival (> max_goal_delay_secs, 1.5 s): stale.
        a.receive(&platform_msg(1, -1.0, true)).unwrap();
        assert_eq!(a.step(0.6, 0.6, &HOVER).phase, LandingPhase::Approach);
        assert_eq!(a.stale_periods(), 2);
        // Fresh, but the vehicle is 0.2 m from its goal.
        a.receive(&platform_msg(2, 0.6, true)).unwrap();
        let mut far = HOVER;
        far[0] = 0.2;
        assert_eq!(a.step(0.62, 0.62, &far).phase, LandingPhase::Approach);
        // Fresh and near (at the goal): landing allowed.
        let mut near = HOVER;
        near[..3].copy_from_slice(&a.goal());
        let d = a.step(0.64, 0.64, &near);
        assert_eq!((d.phase, d.abort), (LandingPhase::Descent, None));
        // It latches although the vehicle is now far from its goal.
        let d = a.step(0.66, 0.66, &far);
        assert_eq!(d.phase, LandingPhase::Descent);
        // No new message for more than 0.5 s (silent since 0.62 s): abort on a stale goal.
        let d = a.step(1.2, 1.2, &HOVER);
        assert_eq!(
            (d.phase, d.abort),
            (LandingPhase::Approach, Some(AbortReason::StaleGoal))
        );
        assert_eq!(a.aborts(), 1);
        // Allowed again, then the platform withdraws the flag.
        a.receive(&platform_msg(3, 1.2, true)).unwrap();
        near[..3].copy_from_slice(&a.goal());
        assert_eq!(a.step(1.22, 1.22, &near).phase, LandingPhase::Descent);
        a.receive(&platform_msg(4, 1.23, false)).unwrap();
        let d = a.step(1.24, 1.24, &HOVER);
        assert_eq!(d.abort, Some(AbortReason::LandingNotPossible));
        assert_eq!(a.aborts(), 2);
        // The goal message carries an increasing sequence number and the time.
        assert_eq!((d.message.seq, d.message.stamp_secs), (8, 1.24));
    }

    #[test]
    fn a_steady_latency_keeps_the_descent_and_the_fifth_abort_gives_up() {
        let mut a = agent(Strategy::Cooperative);
        // The platform's 10 Hz goals behind a steady 0.45 s link, read at 50 Hz: their age
        // at use runs through 0.45-0.55 s, yet the descent holds (a single 0.5 s
        // limit aborted it in every 0.1 s).
        let (mut seq, mut next_stamp_ms) = (0, 600_u64);
        let mut latched = false;
        for i in 0..100_u64 {
            let t_ms = 1000 + 20 * i;
            while next_stamp_ms + 450 <= t_ms {
                seq += 1;
                a.receive(&platform_msg(seq, next_stamp_ms as f64 * 1e-3, true))
                    .unwrap();
                next_stamp_ms += 100;
            }
            let mut near = HOVER;
            near[..3].copy_from_slice(&a.goal());
            let t = t_ms as f64 * 1e-3;
            let d = a.step(t, t, if latched { &HOVER } else { &near });
            assert_eq!(d.abort, None, "at {t} s");
            latched |= d.phase == LandingPhase::Descent;
        }
        // Stale only before the first goal (1.0-1.04 s; it arrives at 1.05 s).
        assert!(latched && a.aborts() == 0 && a.stale_periods() == 3);
        // Five aborted descents (the flag withdrawn each time): the fifth gives up, and no
        // descent follows, however good the flag.
        let mut t = 3.0;
        for k in 1..=6_u64 {
            seq += 1;
            a.receive(&platform_msg(seq, t, true)).unwrap();
            let mut near = HOVER;
            near[..3].copy_from_slice(&a.goal());
            let d = a.step(t + 0.01, t + 0.01, &near);
            seq += 1;
            a.receive(&platform_msg(seq, t + 0.02, false)).unwrap();
            a.step(t + 0.03, t + 0.03, &HOVER);
            let expected = if k <= 5 {
                LandingPhase::Descent
            } else {
                LandingPhase::Approach
            };
            assert_eq!(d.phase, expected, "descent {k}");
            t += 0.1;
        }
        assert_eq!(a.aborts(), 5);
        let g = a.gave_up().unwrap();
        assert_eq!(
            (g.aborted_descents, g.last_abort),
            (5, AbortReason::LandingNotPossible)
        );
        assert!((g.t_secs - 3.43).abs() < 1e-9, "{g:?}");
        assert_eq!(
            g.to_string(),
            "gave-up: 5 aborted descents (last: landing-not-possible) at 3.430 s"
        );
    }

    #[test]
    fn after_an_abort_the_multirotor_latches_again_only_from_the_holding_altitude() {
        // A vehicle still sinking 9 cm below the holding altitude (1.18 m) after an abort,
        // at its goal, with a fresh "possible": it used to latch there, where the landing
        // function's slope is too small for the tilt term to hold it off a rising deck.
        let mut a = agent(Strategy::Cooperative);
        a.receive(&platform_msg(1, 0.0, true)).unwrap();
        let mut low = HOVER;
        low[2] = 1.09;
        a.goal = [0.0, 0.0, 1.10];
        let d = a.step(0.0, 0.0, &low);
        assert_eq!((d.phase, d.abort), (LandingPhase::Approach, None));
        // Within ε_q (5 cm) of the holding altitude it latches.
        a.receive(&platform_msg(2, 0.02, true)).unwrap();
        let mut held = HOVER;
        held[2] = 1.14;
        held[..2].copy_from_slice(&a.goal()[..2]);
        a.goal[2] = 1.14;
        assert_eq!(a.step(0.02, 0.02, &held).phase, LandingPhase::Descent);
        // An abort lifts the goal to the vehicle: the approach brakes the sink at once.
        a.goal[2] = 1.0;
        a.receive(&platform_msg(3, 0.04, false)).unwrap();
        let mut sinking = held;
        sinking[2] = 1.08;
        let d = a.step(0.04, 0.04, &sinking);
        assert_eq!(d.abort, Some(AbortReason::LandingNotPossible));
        assert!(a.goal()[2] >= 1.08 - 0.02 - 1e-9, "{:?}", a.goal());
    }

    /// A plan from `now` of 21 stages at `[x, 0]` sinking 1 cm per stage from 1.10 m at
    /// `vz` m/s: the feet (3 cm below) reach the deck centre (1 m) at stage 7, 0.14 s ahead.
    fn sinking_plan(a: &mut MultirotorAgent, now: f64, x: f64, vz: f64) {
        a.plan.t0_secs = now;
        a.plan.states = (0..21)
            .flat_map(|k| [x, 0.0, 1.10 - 0.01 * f64::from(k), 0.0, 0.0, vz, 0.0, 0.0])
            .collect();
    }

    #[test]
    fn the_touchdown_guard_predicts_the_contact_s_speed_offset_and_tilt() {
        let gate = GatePrediction::default();
        let mut a = agent(Strategy::Cooperative);
        a.receive(&platform_msg(1, 0.0, true)).unwrap();
        a.step(0.0, 0.0, &HOVER);
        // 0.3 m/s at the pad's centre: 0.3 ≤ 0.9 · 0.5.
        sinking_plan(&mut a, 0.0, 0.0, -0.3);
        assert!(
            a.touchdown_guard(&gate, [0.0, 0.0], [0.0, 0.0], 1.0)
                .is_none()
        );
        // 0.5 m/s: beyond 0.45.
        sinking_plan(&mut a, 0.0, 0.0, -0.5);
        assert!(
            a.touchdown_guard(&gate, [0.0, 0.0], [0.0, 0.0], 1.0)
                .is_some()
        );
        // 0.3 m/s 6 cm off the centre, where the pad at 135°/s moves the deck by
        // 2.356 · 0.06 = 0.141 m/s: 0.441 m/s, safe; 8 cm: 0.488 m/s, unsafe.
        sinking_plan(&mut a, 0.0, 0.06, -0.3);
        assert!(
            a.touchdown_guard(&gate, [0.0, 0.0], [0.0, 0.0], 1.0)
                .is_none()
        );
        sinking_plan(&mut a, 0.0, 0.08, -0.3);
        assert!(
            a.touchdown_guard(&gate, [0.0, 0.0], [0.0, 0.0], 1.0)
                .is_some()
        );
        // A plan that stays above the deck is safe at any speed.
        sinking_plan(&mut a, 0.0, 0.0, -0.9);
        assert!(
            a.touchdown_guard(&gate, [0.0, 0.0], [0.0, 0.0], 0.5)
                .is_none()
        );
        // The goal moving 0.2 m/s (its last two, 0.1 s apart) and 0.3 s old: the pad may be
        // 0.2 · (0.3 + 0.14) = 8.8 cm away at the contact (stage 7):
        // 0.35 + 2.356 · 0.088 = 0.56 m/s, unsafe.
        let mut b = agent(Strategy::Cooperative);
        b.receive(&platform_msg(1, 0.0, true)).unwrap();
        b.step(0.1, 0.1, &HOVER);
        let mut moved = platform_msg(2, 0.1, true);
        moved.goal[0] = 0.02;
        b.receive(&moved).unwrap();
        b.step(0.4, 0.4, &HOVER);
        sinking_plan(&mut b, 0.4, 0.02, -0.35);
        assert!((b.peer.goal_speed_m_s() - 0.2).abs() < 1e-9);
        assert!(
            b.touchdown_guard(&gate, [0.02, 0.0], [0.4, 0.4], 1.0)
                .is_some()
        );
        // With the map (the harsh wave, 28° sin(π(5 + t)) at the origin): a contact at the
        // crest (t = 0.5 s) is beyond 0.9 atan 0.3 = 15.0°; at the zero crossing it is not.
        let mut m = agent(Strategy::UavTilt);
        m.receive(&platform_msg(1, 0.0, true)).unwrap();
        m.step(0.0, 0.0, &HOVER);
        sinking_plan(&mut m, 0.0, 0.0, -0.3);
        assert!(
            m.touchdown_guard(&gate, [0.0, 0.0], [0.0, 0.36], 1.0)
                .is_some()
        );
        assert!(
            m.touchdown_guard(&gate, [0.0, 0.0], [0.0, 0.86], 1.0)
                .is_none()
        );
    }

    #[test]
    fn the_gate_latches_only_while_closed() {
        // At q* = (0, 0) the harsh wave is θ = 28° sin(π(5 + t)); φ_open = 0.77 · 28°/√2 =
        // 15.2°. The horizon (0.02..0.4 s) around the zero crossing at t = 1 has an rms of
        // 9.8° (open: no latch); around the crest at t = 0.5 it is 26° (closed: latch).
        let mut a = agent(Strategy::UavTilt);
        a.receive(&platform_msg(1, 0.0, true)).unwrap();
        let d = a.step(0.0, 0.8, &HOVER);
        assert!((d.phi_open_rad.to_degrees() - 0.77 * 28.0 / 2f64.sqrt()).abs() < 0.05);
        assert!(d.predicted_rms_tilt_rad.to_degrees() < 11.0);
        assert_eq!(d.phase, LandingPhase::Approach);
        let d = a.step(0.02, 0.3, &HOVER);
        assert!(d.predicted_rms_tilt_rad.to_degrees() > 20.0);
        assert_eq!(d.phase, LandingPhase::Descent);
    }

    /// An online GP map of the harsh wave over `[qx, qy, t_w]` conditioned on 5 LHS
    /// points of the Experiment 3 box (fixed hyperparameters).
    fn sparse_online_map() -> Rc<crate::tilt::GpMap> {
        use gp::{Dataset, GaussianProcess, InputPeriod, Kernel, PriorMean};
        let wave = WaveModel::harsh();
        let x = gp::latin_hypercube(5, &[-0.5, -0.5, 0.0], &[0.5, 0.5, 2.0], 7).unwrap();
        let inputs: Vec<Vec<f64>> = x.chunks_exact(3).map(<[f64]>::to_vec).collect();
        let targets: Vec<f64> = inputs
            .iter()
            .map(|a| wave.eval([a[0], a[1]], a[2]).value)
            .collect();
        let data = Dataset::new(&inputs, &targets).unwrap();
        let gp = GaussianProcess::builder(Kernel::se_ard(0.01, &[0.4, 1.0, 0.25]), data)
            .noise_variance(1e-6)
            .prior_mean(PriorMean::DataMean)
            .input_period(Some(InputPeriod {
                dim: 2,
                period: 2.0,
            }))
            .build()
            .unwrap();
        Rc::new(crate::tilt::GpMap::online(gp, 100).unwrap())
    }

    #[test]
    fn on_an_online_map_the_gate_waits_for_measurements_near_the_landing_point() {
        let map = sparse_online_map();
        let window = [0.33, 0.67];
        assert!(map.samples_near([0.0, 0.0], 0.1, window).unwrap() < 5);
        let shared: Rc<dyn TiltMap> = map.clone();
        let cfg = MultirotorConfig::default();
        let mut a =
            MultirotorAgent::new(&cfg, Strategy::GpMean, 1.0, 0.5, 1.5, Some(shared)).unwrap();
        // At the crest (t_w = 0.3, see the_gate_latches_only_while_closed) the oracle's gate
        // is closed and the agent latches; the sparse map has no evidence there: no latch.
        a.receive(&platform_msg(1, 0.0, true)).unwrap();
        let d = a.step(0.0, 0.3, &HOVER);
        assert_eq!(d.phase, LandingPhase::Approach);
        // Without data at q* the bound is far above the mean: the prior's σ_η = 0.1 rad².
        let mean_rms = (1..=20)
            .map(|k| {
                map.eval([0.0, 0.0], 0.3 + 0.02 * f64::from(k))
                    .value
                    .max(0.0)
            })
            .sum::<f64>()
            / 20.0;
        assert!(d.predicted_rms_tilt_rad > mean_rms.sqrt() + 0.05, "{d:?}");
        // The platform measures its tilt at q* every 0.05 s for one period.
        let wave = WaveModel::harsh();
        for i in 0..40 {
            let t = 0.05 * f64::from(i);
            map.observe([0.0, 0.0], t, wave.eval([0.0, 0.0], t).value);
        }
        map.recondition().unwrap();
        assert_eq!(map.samples_near([0.0, 0.0], 0.1, window), Some(7));
        a.receive(&platform_msg(2, 0.02, true)).unwrap();
        let d = a.step(0.02, 0.3, &HOVER);
        assert_eq!(d.phase, LandingPhase::Descent, "{d:?}");
        // The landing point moves 0.4 m, where the map has no measurements: abort.
        let mut moved = platform_msg(3, 0.03, true);
        moved.goal[0] = 0.4;
        a.receive(&moved).unwrap();
        let d = a.step(0.04, 0.32, &HOVER);
        assert_eq!(
            (d.phase, d.abort),
            (LandingPhase::Approach, Some(AbortReason::MapUncertain))
        );
    }

    #[test]
    fn a_failed_solve_falls_back_to_the_plan_then_to_the_safe_action() {
        let mut a = agent(Strategy::Cooperative);
        let good = a.step(0.0, 0.0, &HOVER);
        assert_eq!(good.source, CommandSource::Solver);
        let mut bad = HOVER;
        bad[2] = f64::NAN;
        // Within the 0.4 s plan: its input at the elapsed stage.
        let d = a.step(0.1, 0.1, &bad);
        assert_eq!(d.source, CommandSource::PreviousPlan);
        assert!(d.input.iter().all(|v| v.is_finite()));
        // Past the plan: the safe action, which climbs back toward the holding height.
        let mut low_nan = HOVER;
        low_nan[2] = 1.05;
        low_nan[0] = f64::NAN;
        let d = a.step(0.5, 0.5, &low_nan);
        assert_eq!(d.source, CommandSource::SafeAction);
        assert!(
            d.input[2] > 9.81,
            "thrust above hover to climb: {:?}",
            d.input
        );
        assert_eq!(a.stats().failures, 2);
        assert_eq!((a.stats().fallback_plan, a.stats().fallback_safe), (1, 1));
        // And the solver recovers once the measurement is good again.
        assert_eq!(a.step(0.52, 0.52, &HOVER).source, CommandSource::Solver);
    }
}
