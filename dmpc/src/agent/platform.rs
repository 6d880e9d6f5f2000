//! The platform agent (MODEL.md §5.2): the carrier's OCP (the unicycle of MODEL.md §2.2 or
//! the surface vessel) solved every period toward the multirotor's last goal, with the map's
//! cost `N_w (λ_w mean_j μ + λ_v mean_j σ²)` on its own goal, and its report of whether
//! landing is possible (MODEL.md §6, step 2).
//!
//! **Landing possible** with hysteresis: with the multirotor's goal fresh
//! ([`crate::freshness`]) and the platform's distance to its goal `d = |q − g^s|`,
//!
//! ```text
//! possible_t = fresh ∧ d ≤ ε_p       ∧ settled(θ_turn)      if not possible_{t−1}
//! possible_t = fresh ∧ d ≤ ε_p,hold  ∧ settled(2 θ_turn)    if possible_{t−1}
//! settled(θ) = (λ_h = 0) ∨ |ψ_N − ψ_0| ≤ θ                  (θ_turn = HEADING_SETTLED_RAD)
//! ```
//!
//! (`ε_p = 0.05 m`, `ε_p,hold = 0.1 m` by default; `|ψ_N − ψ_0|` the last plan's turn over
//! the horizon, which matters only for the vessel with the heading term at sea). A failed
//! solve falls back to the previous plan, then to the safe action: stop, `[0, 0]`.

use std::rc::Rc;

use solver::{AutoDiff, HessianMode, Settings, SolveError, Solver};

use crate::channel::{AgentKind, GoalInbox, GoalMessage, Rejection};
use crate::config::{CarrierKind, PlatformConfig, SolveMode};
use crate::freshness::{FreshnessLimits, PeerGoal};
use crate::instance::{self, OcpInstance};
use crate::models::Carrier;
use crate::models::carrier::NU as CARRIER_NU;
use crate::models::unicycle::NX as UC_NX;
use crate::mpc::platform::{self, CarrierOcp, HeadingTerm, PlatformOcp, PlatformWeights};
use crate::mpc::usv_platform::{self, UsvPlatformOcp};
use crate::sea::heading::HeadingMap;
use crate::strategy::{self, Strategy};
use crate::tilt::TiltMap;

use super::solve::{CommandSource, Plan, SolveStats, clamp_into, settings_for, usable};

/// The largest turn over the platform's horizon, rad, with which a vessel with the heading
/// term at sea reports "landing possible" (8.6°; held up to twice that).
pub const HEADING_SETTLED_RAD: f64 = 0.15;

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
    /// The surface vessel (`platform.carrier = "usv"`).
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
        // A measurement without a position is at no distance: landing is not possible.
        let dist = match measured {
            [x, y, ..] => (x - self.goal[0]).hypot(y - self.goal[1]),
            _ => f64::NAN,
        };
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
#[allow(clippy::float_cmp)] // exact values by construction (clamps, zeros)
mod tests {
    use super::*;

    fn agent() -> PlatformAgent {
        let limits = FreshnessLimits {
            silence_secs: 0.5,
            max_delay_secs: 1.5,
        };
        let cfg = PlatformConfig::default();
        PlatformAgent::new(&cfg, Strategy::Cooperative, limits, None, None, None).unwrap()
    }

    #[test]
    fn landing_possible_is_set_within_eps_p_and_held_within_eps_p_hold() {
        let mut a = agent();
        let (eps, hold) = (a.config.epsilon_p_m, a.config.epsilon_p_hold_m);
        assert_eq!((eps, hold), (0.05, 0.1));
        // Not set between ε_p and ε_p,hold, nor on a stale goal.
        assert!(!a.landing_possible(true, 0.07));
        assert!(!a.landing_possible(false, 0.0));
        // Set at ε_p, then held up to ε_p,hold, and withdrawn beyond it or when stale.
        assert!(a.landing_possible(true, eps));
        assert!(a.landing_possible(true, 0.07));
        assert!(a.landing_possible(true, hold));
        assert!(!a.landing_possible(true, hold + 1e-9));
        assert!(!a.landing_possible(true, 0.07));
        assert!(a.landing_possible(true, 0.0));
        assert!(!a.landing_possible(false, 0.0));
        // With the heading term the plan's turn must be within 0.15 rad to set, 0.3 to hold.
        a.lambda_h = 1.0;
        a.planned_turn_rad = 0.16;
        assert!(!a.landing_possible(true, 0.0));
        a.planned_turn_rad = HEADING_SETTLED_RAD;
        assert!(a.landing_possible(true, 0.0));
        a.planned_turn_rad = 0.3;
        assert!(a.landing_possible(true, 0.0));
        a.planned_turn_rad = 0.31;
        assert!(!a.landing_possible(true, 0.0));
    }

    #[test]
    fn a_measurement_of_the_wrong_width_is_a_failed_solve_not_a_panic() {
        let mut a = agent();
        for measured in [&[][..], &[0.0][..], &[0.0, 0.0][..]] {
            let d = a.step(0.0, measured);
            assert_eq!(d.source, CommandSource::SafeAction, "{measured:?}");
            assert_eq!(d.input, [0.0, 0.0]);
            assert!(!d.message.landing_possible);
        }
        assert_eq!(a.stats().failures, 3);
        assert_eq!(a.step(0.1, &[0.0, 0.0, 0.0]).source, CommandSource::Solver);
    }
}
