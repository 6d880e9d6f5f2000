//! The multirotor agent: its OCP (MODEL.md §5.1) solved every period from its measured
//! state and the platform's last goal, and the landing logic around it (MODEL.md §6).
//!
//! Each period at trial time `t` (wave clock `t_w`), with the deck's centre at
//! `z_d = z_d0 + h` (`h` the measured heave, 0 off the sea):
//!
//! 1. **The gate's prediction** at the platform's goal `q*` ([`super::gate`]): `φ_open`,
//!    the horizon's bound `ū` on the mean squared tilt, its largest tilt `φ̄`, `λ_u`, and
//!    on an online map whether it has the evidence to land.
//! 2. **The holding altitude** above the deck
//!    `h_hold = max(h_d + 0.02, l_f + ½ s sin φ̄ + c_d)` ([`crate::landing::holding_altitude_m`]).
//! 3. **Abort or latch** ([`MultirotorAgent::step`]): a descent aborts on a stale goal
//!    ([`crate::freshness`]), the platform's "not possible", lost evidence or an unsafe
//!    touchdown ([`super::touchdown`]); an approach latches into the descent on a fresh
//!    "possible" when `|p − g^m| ≤ ε_q`, `z ≥ z_d0 + ĥ + h_hold − ε_q` (`ĥ` the heave's
//!    crest), the vehicle within `s/8` of where the pad's centre may be, the map has the
//!    evidence, the measured deck has not contradicted the map, and the gate is closed,
//!    `√ū > φ_open` (or can never close); never after giving up.
//! 4. **The OCP's parameters**: the coupling altitude `z_c = z_d` in the descent and
//!    `z_d0 + ĥ + h_hold` in the approach; the tilt term's weight `c_tilt = λ_u N ū` in the
//!    descent, 0 in the approach.
//! 5. **The goal's box**: the arena in x-y, and the goal altitude's trust region
//!    `max(g_z,prev − Δz_g, z_d0 + h) ≤ g_z ≤ max(min(g_z,prev + Δz_g, z_top), lower)`
//!    (`Δz_g = multirotor.goal_step_m`, 0.02 m; `z_top` the arena's top, or with
//!    `gate.cap_at_holding` in the descent `z_d + h_hold`).
//! 6. **The solve**, from `x_0` clamped just inside the state box; a failure falls back to
//!    the previous plan and then the safe action ([`super::solve`],
//!    [`super::safe_action`]), and during a descent aborts it.
//!
//! An abort lifts the goal to the vehicle, `g_z ← min(max(g_z, z), z_top)`, so the trust
//! region brakes the descent at once. The `max_aborted_descents`-th abort gives up
//! ([`GiveUp`]).

use std::rc::Rc;

use serde::{Deserialize, Serialize};
use solver::{AutoDiff, HessianMode, SolveError, Solver};

use crate::channel::{AgentKind, GoalInbox, GoalMessage, Rejection};
use crate::config::{MultirotorConfig, SolveMode, TouchdownConfig};
use crate::freshness::PeerGoal;
use crate::instance::{self, OcpInstance};
use crate::landing;
use crate::models::TiltingPad;
use crate::models::multirotor::{NU as MR_NU, NX as MR_NX};
use crate::mpc::multirotor::{self, MultirotorOcp, Param};
use crate::strategy::Strategy;
use crate::tilt::TiltMap;

use super::deck::DeckMotion;
use super::gate::{self, GatePrediction};
use super::safe_action::safe_altitude_input;
use super::solve::{CommandSource, Plan, SolveStats, clamp_into, settings_for, usable};
use super::touchdown::{self, GuardInputs, GuardTrip};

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
    /// (`agent::touchdown`).
    UnsafeTouchdown,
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
    /// The deck's measured heave and tilt ([`MultirotorAgent::set_deck_heave`],
    /// [`MultirotorAgent::set_deck_tilt`]) and their recent history.
    deck: DeckMotion,
    /// The touchdown's limits the guard keeps a margin to
    /// ([`MultirotorAgent::set_touchdown_limits`]).
    touchdown: TouchdownConfig,
    /// The pad's largest tilt rate, rad/s (the guard's bound on the deck's motion at an
    /// off-centre contact).
    pad_rate_rad_s: f64,
    /// The touchdown guard measured the deck steeper than the map's bound allowed
    /// ([`GuardTrip::MeasuredSteep`]): the descent does not latch again on this map.
    map_contradicted: bool,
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
            deck: DeckMotion::default(),
            touchdown: TouchdownConfig::default(),
            pad_rate_rad_s: TiltingPad::default().max_rate_rad_s,
            map_contradicted: false,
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
                let z_hold = self.deck_height_m + self.deck.crest_m() + self.hold_above_deck_m;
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
        self.deck.set_heave(heave_m);
    }

    /// The deck's measured tilt `φ_m = arccos(cos α cos β)`, rad (at sea, with the heave):
    /// the touchdown guard also bounds the tilt at contact by `φ_m + max(0, φ̇_m) τ`
    /// (the touchdown guard). A non-finite value is ignored.
    pub fn set_deck_tilt(&mut self, tilt_rad: f64) {
        self.deck.set_tilt(tilt_rad);
    }

    /// The touchdown's limits (`[touchdown]`, MODEL.md §8) and the pad's largest tilt rate and
    /// range the touchdown guard uses (`touchdown_guard`); the defaults'
    /// until set.
    pub fn set_touchdown_limits(&mut self, touchdown: &TouchdownConfig, pad: &TiltingPad) {
        self.touchdown = touchdown.clone();
        if pad.max_rate_rad_s.is_finite() && pad.max_rate_rad_s >= 0.0 {
            self.pad_rate_rad_s = pad.max_rate_rad_s;
        }
    }

    /// The touchdown guard ([`touchdown::touchdown_guard`]) on the last plan, with this
    /// vehicle's feet, pad, limits and measured deck.
    fn touchdown_guard(
        &self,
        gate: &GatePrediction,
        q: [f64; 2],
        clocks: [f64; 2],
        z_d: f64,
    ) -> Option<GuardTrip> {
        let inputs = GuardInputs {
            plan: &self.plan,
            dt_secs: self.config.mpc.dt_secs,
            feet_offset_m: self.config.feet_offset_m,
            pad_side_m: self.pad_side_m,
            pad_rate_rad_s: self.pad_rate_rad_s,
            touchdown: &self.touchdown,
            heave_rate_m_s: self.deck.heave_rate_m_s(),
            measured_tilt: self.deck.measured_tilt(),
            map: self.map.as_deref(),
            peer: &self.peer,
        };
        touchdown::touchdown_guard(&inputs, gate, q, clocks, z_d)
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

    /// How far from the pad's centre a point `p` may be at `ahead` s from `now_secs`, m
    /// ([`touchdown::pad_offset_bound_m`]).
    fn pad_offset_bound_m(&self, p: [f64; 2], q: [f64; 2], now_secs: f64, ahead: f64) -> f64 {
        touchdown::pad_offset_bound_m(&self.peer, p, q, now_secs, ahead)
    }

    /// One period at trial time `now_secs` with the wave clock `t_wave_secs` and the
    /// measured state `[x, y, z, v_x, v_y, v_z, φ, θ]`: the gate's prediction at the
    /// platform's goal, the holding altitude, abort or latch, the OCP's parameters
    /// (`z_c`, `c_tilt = λ_u N ū` in the descent), the goal's trust region and the solve or
    /// its fallback, in the order of the module's doc. A non-finite measurement fails the
    /// solve (the fallback acts).
    pub fn step(
        &mut self,
        now_secs: f64,
        t_wave_secs: f64,
        measured: &[f64; MR_NX],
    ) -> MultirotorDecision {
        let (fresh, platform_goal) = self.peer_goal(now_secs);
        self.deck.note(now_secs);
        let cfg = &self.config;
        let z_d = self.deck_height_m + self.deck.heave_m;

        // The map's prediction at the landing location over the horizon.
        let n = cfg.mpc.horizon;
        let gate = self
            .map
            .as_ref()
            .map_or_else(GatePrediction::default, |map| {
                gate::predict(&self.config, map.as_ref(), platform_goal, t_wave_secs)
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
                self.deck_height_m + self.deck.crest_m() + self.hold_above_deck_m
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
    /// (MODEL.md §6 step 4) `|g_z − g_z,prev| ≤ Δz_g` above the deck's floor; during a descent
    /// with `gate.cap_at_holding`, no higher than the holding altitude above the deck `z_d`.
    fn goal_box(&self, descending: bool, z_d: f64) -> ([f64; 3], [f64; 3]) {
        let cfg = &self.config;
        let mut lb = self.goal_lb;
        let mut ub = self.goal_ub;
        lb[2] = (self.goal[2] - cfg.goal_step_m).max(self.goal_lb[2] + self.deck.heave_m);
        let mut top = self.goal_ub[2];
        if descending && cfg.gate.cap_at_holding {
            // The gate holds the goal at the holding altitude, never above it.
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
        let z_hold = self.deck_height_m + self.deck.crest_m() + self.hold_above_deck_m;
        safe_altitude_input(&self.config.model, x, z_hold, 0.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tilt::WaveModel;
    use std::f64::consts::PI;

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
        // Each period holds at the altitude for the largest tilt the map predicts at q* over
        // the horizon: at the origin the harsh wave is 28° |sin(π t)|, so
        // φ̄(t) = max_{k=1..20} 28° |sin(π (t + 0.02 k))| and the hold is
        // max(0.18, 0.13 + 0.25 sin φ̄(t)) (never below 15.8°, a window's least peak: raised).
        let mut b = agent(Strategy::Proposed);
        assert!((b.hold_above_deck_m() - 0.18).abs() < 1e-15);
        b.receive(&platform_msg(1, 0.0, false)).unwrap();
        for k in 0..60 {
            let t = 0.02 * f64::from(k);
            b.step(t, t, &HOVER);
            let peak = (1..=20)
                .map(|j| 28_f64.to_radians() * (PI * (t + 0.02 * f64::from(j))).sin().abs())
                .fold(0.0, f64::max);
            let want = 0.18_f64.max(0.13 + 0.25 * peak.sin());
            let got = b.hold_above_deck_m();
            assert!((got - want).abs() < 1e-12, "t = {t}: {got} vs {want}");
            assert!(want > 0.19, "t = {t}: {want}");
        }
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
        // at its goal, with a fresh "possible" does not latch: there the landing function's
        // slope is too small for the tilt term to hold it off a rising deck.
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
        // Lifted from 1.0 to the vehicle's 1.08 m, then moved by the solve within the trust
        // region Δz_g = 0.02 m: 1.06..1.10 m (from 1.0 it could reach only 1.02 m).
        let z = a.goal()[2];
        assert!((1.06 - 1e-9..=1.10 + 1e-9).contains(&z), "{:?}", a.goal());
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
        use GuardTrip::{FastOrOff, MapSteep};
        let gate = GatePrediction::default();
        let mut a = agent(Strategy::Cooperative);
        a.receive(&platform_msg(1, 0.0, true)).unwrap();
        a.step(0.0, 0.0, &HOVER);
        let guard = |a: &MultirotorAgent, q: [f64; 2], clocks: [f64; 2], z_d: f64| {
            a.touchdown_guard(&gate, q, clocks, z_d)
        };
        // At the pad's centre the contact speed is the plan's: 0.3 m/s ≤ 0.9 · 0.5 m/s;
        // 0.5 m/s is beyond.
        sinking_plan(&mut a, 0.0, 0.0, -0.3);
        assert_eq!(guard(&a, [0.0, 0.0], [0.0, 0.0], 1.0), None);
        sinking_plan(&mut a, 0.0, 0.0, -0.5);
        assert_eq!(guard(&a, [0.0, 0.0], [0.0, 0.0], 1.0), Some(FastOrOff));
        // r off the centre the pad tilting at 135°/s = 0.75π rad/s adds 0.75π r: at 0.3 m/s
        // the margin 0.45 m/s is reached at r = 0.15/(0.75π) = 63.66 mm (63.6 mm: 0.44986
        // m/s, safe; 63.7 mm: 0.45009 m/s, unsafe).
        sinking_plan(&mut a, 0.0, 0.0636, -0.3);
        assert_eq!(guard(&a, [0.0, 0.0], [0.0, 0.0], 1.0), None);
        sinking_plan(&mut a, 0.0, 0.0637, -0.3);
        assert_eq!(guard(&a, [0.0, 0.0], [0.0, 0.0], 1.0), Some(FastOrOff));
        // Off the pad: beyond ¼ s = 0.125 m, at any speed (at r = 0.13 and 0.001 m/s the
        // speed is 0.307 m/s, below the margin).
        sinking_plan(&mut a, 0.0, 0.13, -0.001);
        assert_eq!(guard(&a, [0.0, 0.0], [0.0, 0.0], 1.0), Some(FastOrOff));
        // A plan that stays above the deck is safe at any speed.
        sinking_plan(&mut a, 0.0, 0.0, -0.9);
        assert_eq!(guard(&a, [0.0, 0.0], [0.0, 0.0], 0.5), None);
        // A contact beyond the 0.3 s look-ahead is not judged: the feet (1.07 − 0.01 k m)
        // meet a deck at 0.935 m at stage 14, 0.28 s ahead (judged), one at 0.915 m at
        // stage 16, 0.32 s ahead (not).
        sinking_plan(&mut a, 0.0, 0.0, -0.9);
        assert_eq!(guard(&a, [0.0, 0.0], [0.0, 0.0], 0.935), Some(FastOrOff));
        assert_eq!(guard(&a, [0.0, 0.0], [0.0, 0.0], 0.915), None);
        // The goal moving 0.2 m/s (its last two, 0.1 s apart) and 0.3 s old: the pad may be
        // 0.2 · (0.3 + 0.14) = 8.8 cm away at the contact (stage 7):
        // 0.35 + 0.75π · 0.088 = 0.557 m/s, unsafe; standing still it is 0.35 m/s, safe.
        let mut b = agent(Strategy::Cooperative);
        b.receive(&platform_msg(1, 0.0, true)).unwrap();
        b.step(0.1, 0.1, &HOVER);
        let mut moved = platform_msg(2, 0.1, true);
        moved.goal[0] = 0.02;
        b.receive(&moved).unwrap();
        b.step(0.4, 0.4, &HOVER);
        sinking_plan(&mut b, 0.4, 0.02, -0.35);
        assert!((b.peer.goal_speed_m_s() - 0.2).abs() < 1e-9);
        assert!((b.pad_offset_bound_m([0.02, 0.0], [0.02, 0.0], 0.4, 0.14) - 0.088).abs() < 1e-12);
        assert_eq!(guard(&b, [0.02, 0.0], [0.4, 0.4], 1.0), Some(FastOrOff));
        sinking_plan(&mut a, 0.0, 0.0, -0.35);
        assert_eq!(guard(&a, [0.0, 0.0], [0.0, 0.0], 1.0), None);
        // With the map (the harsh wave, 28° |sin(π t)| at the origin) the tilt at the
        // contact's stage and the next (t_w + 0.14 s and t_w + 0.16 s) is held to
        // 0.9 atan 0.3 = 15.029°: the crest (t_w = 0.36, 28°) is beyond; at t_w = 0.02
        // (0.16 s, 0.18 s: 13.49°, 15.003°) it is within; at t_w = 0.03 (0.19 s: 15.74°) beyond;
        // at the zero crossing (t_w = 0.86) within.
        let mut m = agent(Strategy::UavTilt);
        m.receive(&platform_msg(1, 0.0, true)).unwrap();
        m.step(0.0, 0.0, &HOVER);
        sinking_plan(&mut m, 0.0, 0.0, -0.3);
        assert_eq!(guard(&m, [0.0, 0.0], [0.0, 0.36], 1.0), Some(MapSteep));
        assert_eq!(guard(&m, [0.0, 0.0], [0.0, 0.02], 1.0), None);
        assert_eq!(guard(&m, [0.0, 0.0], [0.0, 0.03], 1.0), Some(MapSteep));
        assert_eq!(guard(&m, [0.0, 0.0], [0.0, 0.86], 1.0), None);
    }

    #[test]
    fn the_gate_latches_only_while_closed() {
        // At q* = (0, 0) the harsh wave is θ = 28° sin(π(5 + t)). Over a period the 40
        // even phases average sin² to exactly ½: φ_open = 0.77 · 28°/√2 = 15.245°. Over the
        // horizon t_w + 0.02 k, k = 1..20, the rms is 28° √((1/20) Σ_k sin²(π t_k)): from
        // t_w = 0.8 (around the zero crossing at t = 1) 9.783° (open: no latch); from
        // t_w = 0.3 (around the crest at t = 0.5) 26.235° (closed: latch). The agent's
        // values may differ from these sums only by rounding (1e-9°).
        let horizon_rms_deg = |t_w: f64| {
            let mean = (1..=20)
                .map(|k| (PI * (t_w + 0.02 * f64::from(k))).sin().powi(2))
                .sum::<f64>()
                / 20.0;
            28.0 * mean.sqrt()
        };
        let mut a = agent(Strategy::UavTilt);
        a.receive(&platform_msg(1, 0.0, true)).unwrap();
        let d = a.step(0.0, 0.8, &HOVER);
        let phi_open_deg = 0.77 * 28.0 / 2f64.sqrt();
        assert!((d.phi_open_rad.to_degrees() - phi_open_deg).abs() < 1e-9);
        assert!((phi_open_deg - 15.245).abs() < 5e-4);
        let rms = d.predicted_rms_tilt_rad.to_degrees();
        assert!((rms - horizon_rms_deg(0.8)).abs() < 1e-9, "{rms}");
        assert!((rms - 9.783).abs() < 5e-4, "{rms}");
        assert_eq!(d.phase, LandingPhase::Approach);
        let d = a.step(0.02, 0.3, &HOVER);
        let rms = d.predicted_rms_tilt_rad.to_degrees();
        assert!((rms - horizon_rms_deg(0.3)).abs() < 1e-9, "{rms}");
        assert!((rms - 26.235).abs() < 5e-4, "{rms}");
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
        // The bound is the horizon's mean of μ_k + κ σ_k (κ = 2, σ_k the latent standard
        // deviation) at the stages t_w + 0.02 k.
        let mean_ucb = (1..=20)
            .map(|k| {
                let t = 0.3 + 0.02 * f64::from(k);
                let mu = map.eval([0.0, 0.0], t).value;
                mu + 2.0 * map.variance([0.0, 0.0], t).value.max(0.0).sqrt()
            })
            .sum::<f64>()
            / 20.0;
        let want = mean_ucb.max(0.0).sqrt();
        assert!(
            (d.predicted_rms_tilt_rad - want).abs() < 1e-12,
            "{d:?} vs {want}"
        );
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
        // Past the plan: the safe action, which climbs back toward the holding altitude
        // z_h = z_d + h_hold by T = g + 4 (z_h − z) − 3 v_z, level (at rest: θ_c = φ_c = 0).
        let mut low_nan = HOVER;
        low_nan[2] = 1.05;
        low_nan[0] = f64::NAN;
        let d = a.step(0.5, 0.5, &low_nan);
        assert_eq!(d.source, CommandSource::SafeAction);
        let g = MultirotorConfig::default().model.gravity;
        let thrust = g + 4.0 * (1.0 + a.hold_above_deck_m() - 1.05);
        // Cooperative: no map, so h_hold = h_d + 0.02 and T = g + 4 · 0.13.
        assert!((a.hold_above_deck_m() - 0.18).abs() < 1e-15);
        assert!((thrust - (g + 0.52)).abs() < 1e-12);
        assert_eq!(d.input[..2], [0.0, 0.0]);
        assert!(
            (d.input[2] - thrust).abs() < 1e-12,
            "{:?} vs {thrust}",
            d.input
        );
        assert_eq!(a.stats().failures, 2);
        assert_eq!((a.stats().fallback_plan, a.stats().fallback_safe), (1, 1));
        // And the solver recovers once the measurement is good again.
        assert_eq!(a.step(0.52, 0.52, &HOVER).source, CommandSource::Solver);
    }
}
