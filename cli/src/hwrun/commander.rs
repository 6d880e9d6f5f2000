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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn failures_count_up_until_a_solve_resets_them() {
        assert_eq!(count_failure(3, CommandSource::Solver), 0);
        assert_eq!(count_failure(3, CommandSource::PreviousPlan), 4);
        assert_eq!(count_failure(0, CommandSource::SafeAction), 1);
        assert_eq!(count_failure(u32::MAX, CommandSource::SafeAction), u32::MAX);
    }

    /// The trial periods `k < n` in which the platform stepped (the carrier got a command).
    fn platform_periods(agents: &mut LocalAgents, config: &HwTrialConfig, n: u64) -> Vec<u64> {
        let tc = &config.trial;
        let mut x_m = [0.0; MR_NX];
        x_m[..3].copy_from_slice(&tc.multirotor.start_m);
        let x_s = tc.platform.start;
        let body = |p: [f64; 3]| Measured {
            position_m: p,
            orientation_wxyz: [1.0, 0.0, 0.0, 0.0],
            velocity_mps: [0.0; 3],
        };
        let period = config.hw.control_period_secs;
        (0..n)
            .filter(|&k| {
                let t = period * (k + 1) as f64;
                let p = TrialPeriod {
                    k,
                    now: t,
                    t,
                    t_wave: t,
                    x_m: &x_m,
                    x_s: &x_s,
                    bodies: [body(tc.multirotor.start_m), body([x_s[0], x_s[1], 1.0])],
                };
                agents.trial_period(&p).u_s.is_some()
            })
            .collect()
    }

    #[test]
    fn the_platform_steps_every_round_one_over_its_rate_times_the_period() {
        // 10 Hz and 20 ms: n_p = round(1 / (10 · 0.02)) = 5, first in period 0.
        let config = HwTrialConfig::from_toml("").unwrap();
        let mut agents = LocalAgents::new(&config, &MapChoice::Oracle).unwrap();
        assert_eq!(platform_periods(&mut agents, &config, 11), [0, 5, 10]);
        // 8 Hz: 1 / (8 · 0.02) = 6.25 → every 6 periods.
        let config = HwTrialConfig::from_toml("[platform.mpc]\nrate_hz = 8.0\n").unwrap();
        let mut agents = LocalAgents::new(&config, &MapChoice::Oracle).unwrap();
        assert_eq!(platform_periods(&mut agents, &config, 13), [0, 6, 12]);
        let summary = agents.finish(0.0);
        assert_eq!(summary.platform_solves.count, 3);
        assert_eq!(summary.multirotor_solves.count, 13);
    }
}
