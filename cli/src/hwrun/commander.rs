//! Where the trial phase's vehicle commands come from: a [`Commander`]. In `run --hw` it is
//! [`LocalAgents`], the simulator's two agents (dmpc's
//! [`MultirotorAgent`](dmpc::agent::MultirotorAgent) and
//! [`PlatformAgent`](dmpc::agent::PlatformAgent), with their landing logic) in this process,
//! their goal messages through a [`SimChannel`] each way; in `world --hw` (feature `zenoh`)
//! it is `super::remote::RemoteAgents`, the agent processes over zenoh. Each trial period
//! the loop hands the commander what it measured ([`TrialPeriod`]) and sends what it
//! returns ([`PeriodCommands`]).
//!
//! [`LocalAgents`] steps the platform every `n_p = max(1, round(1 / (f_p · Δt)))` control
//! periods (`f_p = platform.mpc.rate_hz`, `Δt = hw.control_period_secs`), first in its
//! period, then the multirotor every period; `hw.max_solver_failures` consecutive periods
//! of an agent without a solver command are a [`Fault::SolverFailures`].

use dmpc::agent::{CommandSource, LandingPhase};
use dmpc::channel::{Channel, ChannelStats, GoalMessage, SimChannel};
use dmpc::models::multirotor::NX as MR_NX;
use dmpc::sim::{Agents, MapChoice, SimError, SolveTimeSummary, build_agents};

use super::config::HwTrialConfig;
use super::report::{Fault, HwRunError};

/// One body as the loop measures it (from the pose estimates).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measured {
    /// Position, world, m.
    pub position_m: [f64; 3],
    /// World-from-body unit quaternion `[w, x, y, z]` of the newest pose.
    pub orientation_wxyz: [f64; 4],
    /// Filtered velocity, world, m/s.
    pub velocity_mps: [f64; 3],
}

/// What the loop knows in one period of the trial phase.
#[derive(Debug, Clone, Copy)]
pub struct TrialPeriod<'a> {
    /// Trial periods before this one (0 in the first).
    pub k: u64,
    /// Host time, s since the run started.
    pub now: f64,
    /// Trial time (since the agents started), s.
    pub t: f64,
    /// Wave time (`t` plus the trial's wave offset), s.
    pub t_wave: f64,
    /// The multirotor's measured state `[p, v, φ, θ]`.
    pub x_m: &'a [f64; MR_NX],
    /// The carrier's measured state `[p_x, p_y, ψ]`.
    pub x_s: &'a [f64; 3],
    /// Both bodies, multirotor then carrier.
    pub bodies: [Measured; 2],
}

/// The vehicle commands of one trial period.
#[derive(Debug, Clone, PartialEq)]
pub struct PeriodCommands {
    /// The multirotor's `[φ_c, θ_c, T]` (sent every period).
    pub u_m: [f64; 3],
    /// The carrier's `(v, ω)`, in the periods it is sent.
    pub u_s: Option<[f64; 2]>,
    /// Whether the multirotor's landing logic is descending (known in-process only).
    pub descent: bool,
    /// A fault of the agents' side (repeated solver failures, a lost agent).
    pub fault: Option<Fault>,
}

/// The agents' side of the summary.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct AgentsSummary {
    /// Descents abandoned by the landing logic.
    pub descents_aborted: u64,
    /// Multirotor solves.
    pub multirotor_solves: SolveTimeSummary,
    /// Platform solves.
    pub platform_solves: SolveTimeSummary,
    /// Multirotor → platform messages.
    pub messages_to_platform: ChannelStats,
    /// Platform → multirotor messages.
    pub messages_to_multirotor: ChannelStats,
}

/// Where the trial phase's vehicle commands come from: the two agents in this process
/// ([`LocalAgents`], `run --hw`) or remote agents over zenoh (`remote::RemoteAgents`,
/// `world --hw`, feature `zenoh`). The loop ([`run_hw_loop`](super::trial::run_hw_loop)) is the same.
pub trait Commander {
    /// After pre-flight, before arming: returns once the agents are ready (at once if
    /// they already are: it may be called before the rig is set up, too).
    ///
    /// # Errors
    /// [`HwRunError::Agents`] if they cannot be reached.
    fn ready(&mut self) -> Result<(), HwRunError> {
        Ok(())
    }

    /// Every period in every phase, after the loop's own watchdogs, at host time `now`
    /// (`t`: trial time once the trial has started): the agents' housekeeping, and a fault
    /// if an agent is lost.
    fn watch(&mut self, _now: f64, _t: Option<f64>) -> Option<Fault> {
        None
    }

    /// The commands of one period of the trial phase.
    fn trial_period(&mut self, p: &TrialPeriod<'_>) -> PeriodCommands;

    /// Called once when the abort path starts (no more trial periods follow).
    fn aborting(&mut self) {}

    /// After the loop (`t`: host time): the agents' side of the result.
    fn finish(&mut self, now: f64) -> AgentsSummary;
}

/// The simulator's two agents in this process (`run --hw`), their goals through a
/// [`SimChannel`] each way: the platform steps every `round(1 / (rate · period))`
/// periods, first in its period, then the multirotor.
#[derive(Debug)]
pub struct LocalAgents {
    multirotor: dmpc::agent::MultirotorAgent,
    platform: dmpc::agent::PlatformAgent,
    to_platform: SimChannel,
    to_multirotor: SimChannel,
    inbox: Vec<GoalMessage>,
    pf_every: u64,
    max_solver_failures: u32,
    mr_failures: u32,
    pf_failures: u32,
}

impl LocalAgents {
    /// Builds both agents of the trial.
    ///
    /// # Errors
    /// [`HwRunError::Setup`] if they cannot be built.
    pub fn new(config: &HwTrialConfig, map: &MapChoice) -> Result<Self, HwRunError> {
        let tc = &config.trial;
        if tc.sea.is_some() {
            // The hardware's deck is the pad: `pad wave --sea` plays a sea's roll and pitch
            // on it, but a trial's maps at sea follow the simulated deck only.
            return Err(HwRunError::Setup(SimError::Config(
                dmpc::config::ConfigError::Invalid {
                    field: "sea".into(),
                    reason: "a hardware trial does not run at sea yet (the pad cannot heave; \
                             use `dmpc-cli pad wave --sea` to play a sea on the pad)"
                        .into(),
                },
            )));
        }
        if tc.platform.carrier != dmpc::config::CarrierKind::Unicycle {
            // The testbed's carrier is the Husky.
            return Err(HwRunError::Setup(SimError::Config(
                dmpc::config::ConfigError::Invalid {
                    field: "platform.carrier".into(),
                    reason: "the testbed's carrier is the Husky: a hardware trial runs \
                             `carrier = \"unicycle\"` only"
                        .into(),
                },
            )));
        }
        let Agents {
            multirotor,
            platform,
            gp_map: _,
            live_deck: _,
        } = build_agents(tc, map)?;
        let period = config.hw.control_period_secs;
        Ok(Self {
            multirotor,
            platform,
            to_platform: SimChannel::new(tc.channel.clone(), tc.seed ^ 0x5157),
            to_multirotor: SimChannel::new(tc.channel.clone(), tc.seed ^ 0xA11C),
            inbox: Vec::new(),
            pf_every: ((1.0 / tc.platform.mpc.rate_hz) / period).round().max(1.0) as u64,
            max_solver_failures: config.hw.max_solver_failures,
            mr_failures: 0,
            pf_failures: 0,
        })
    }
}

impl Commander for LocalAgents {
    fn trial_period(&mut self, p: &TrialPeriod<'_>) -> PeriodCommands {
        let t = p.t;
        let mut u_s = None;
        if p.k.is_multiple_of(self.pf_every) {
            self.to_platform.receive(t, &mut self.inbox);
            for msg in self.inbox.drain(..) {
                let _ = self.platform.receive(&msg);
            }
            let d = self.platform.step(t, p.x_s);
            self.to_multirotor.send(t, d.message);
            self.pf_failures = count_failure(self.pf_failures, d.source);
            u_s = Some(d.input);
        }
        self.to_multirotor.receive(t, &mut self.inbox);
        for msg in self.inbox.drain(..) {
            let _ = self.multirotor.receive(&msg);
        }
        let d = self.multirotor.step(t, p.t_wave, p.x_m);
        self.to_platform.send(t, d.message);
        self.mr_failures = count_failure(self.mr_failures, d.source);
        let fault = [
            ("multirotor", self.mr_failures),
            ("platform", self.pf_failures),
        ]
        .into_iter()
        .find(|&(_, n)| n >= self.max_solver_failures)
        .map(|(agent, n)| Fault::SolverFailures {
            agent: agent.into(),
            periods: n,
        });
        PeriodCommands {
            u_m: d.input,
            u_s,
            descent: d.phase == LandingPhase::Descent,
            fault,
        }
    }

    fn finish(&mut self, _now: f64) -> AgentsSummary {
        AgentsSummary {
            descents_aborted: self.multirotor.aborts(),
            multirotor_solves: SolveTimeSummary::from_stats(self.multirotor.stats()),
            platform_solves: SolveTimeSummary::from_stats(self.platform.stats()),
            messages_to_platform: self.to_platform.stats(),
            messages_to_multirotor: self.to_multirotor.stats(),
        }
    }
}

/// Consecutive periods without a solver command: reset by a solve, else one more.
fn count_failure(n: u32, source: CommandSource) -> u32 {
    if source == CommandSource::Solver {
        0
    } else {
        n.saturating_add(1)
    }
}
