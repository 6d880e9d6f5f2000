//! `dmpc-cli world --hw CONFIG`: the hardware loop as the world node of the distributed
//! system. Its commands come from the two agent processes (`dmpc-cli agent multirotor`,
//! `dmpc-cli agent platform`) over zenoh instead of from agents in this process; pre-flight,
//! the geofence, every watchdog, the take-off and the abort path are the loop's own
//! ([`run_hw_loop`](super::trial::run_hw_loop)), unchanged.
//!
//! Each trial period `k` ([`RemoteAgents`] as the loop's [`Commander`]):
//! 1. both bodies' measured poses (position, the newest orientation, the filtered
//!    velocity) are published, stamped with the trial time;
//! 2. the clock: trial period `k` (at trial time `(k + 1) · period`: the trial starts
//!    in the period the take-off ends) is the agents' schedule step
//!    `i = (k + 1) · round(period / dt)` ([`Schedule`] of the trial, `dt = sim_dt_secs`),
//!    so the agents due at `i` step on it. **Lockstep** (the simulated rig on its [`SimClock`](super::SimClock), without
//!    `--real-time`): the clock `(i, i dt)` is published on a period where an agent is
//!    due and the loop waits for each due agent's command stamped `i dt` (at most
//!    `distributed.peer_timeout_secs` of wall time), as [`dmpc::distributed::run_world`]
//!    does; the agents step in the in-process order (the platform first in its period).
//!    **Real time** (`--real-time`, and always with real vehicles): the clock is
//!    published every period (the agents measure their offset from it) and the newest
//!    command is used;
//! 3. the multirotor's command is used if it is fresh (lockstep: stamped this period;
//!    real time: arrived within 1.5 periods); otherwise the multirotor holds the altitude
//!    it had when the commands stopped, level, no descent (the guard shared with the
//!    simulated world, [`CommandGuard`]), and
//!    once its newest command is older than `hw.max_command_age_secs` that is a
//!    [`Fault::StaleCommand`]. The carrier's command is forwarded to the ground robot
//!    when a new one arrives (lockstep: in the platform's periods); without new ones the
//!    robot's own command watchdog stops it, and a silent platform is lost (below).
//!
//! Every period, in every phase: heartbeats, and an agent silent for longer than
//! `distributed.peer_timeout_secs` (or out of its loop) is a [`Fault::AgentLost`]. A fault
//! starts the loop's abort path: the remote commands are ignored from then on, the
//! carrier is stopped, the pad levelled, the multirotor held and landed by the loop's
//! safe action. Commands out of the models' ranges ([`CommandLimits`]) are dropped and
//! counted. The pad's tilt is the loop's own (the wave at the carrier's position).
//!
//! The agents need a schedule on the loop's periods, stepping as `run --hw` steps them:
//! `multirotor.mpc.rate_hz = 1 / hw.control_period_secs`, the platform's period a whole
//! number of control periods, and both `start_offset_secs` one control period (the first
//! trial period, where `run --hw` steps both, the platform first);
//! [`RemoteAgents::new`] names the field otherwise.

use std::time::Duration;

use dmpc::channel::AgentKind;
use dmpc::config::ConfigError;
use dmpc::distributed::{CommandGuard, CommandLimits, Commands, PeerEvent, Timing, WorldLink};
use dmpc::liveness::PeerStatus;
use dmpc::models::Multirotor;
use dmpc::net::{InboxStats, NetConfig};
use dmpc::sim::Schedule;
use dmpc::wire::{NodeState, Pose, Vehicle};
use serde::{Deserialize, Serialize};

use super::commander::{AgentsSummary, Commander, PeriodCommands, TrialPeriod};
use super::config::HwTrialConfig;
use super::report::{Fault, HwRunError};

/// What the hardware world node saw of the remote agents.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct RemoteReport {
    /// Agents lost and back (trial time; 0 before the trial).
    pub events: Vec<PeerEvent>,
    /// Lockstep waits for a command that ended at the timeout.
    pub waits_timed_out: u64,
    /// Trial periods in which the multirotor held its altitude for want of a fresh
    /// command.
    pub held_periods: u64,
    /// Commands dropped for values out of range.
    pub commands_dropped: u64,
    /// Carrier commands forwarded to the ground robot.
    pub carrier_commands: u64,
    /// The inbox's counters (malformed messages, unknown senders).
    pub inbox: InboxStats,
}

/// The trial phase's commands from remote agents over zenoh (see the module's
/// documentation).
pub struct RemoteAgents {
    link: WorldLink,
    lockstep: bool,
    schedule: Schedule,
    steps_per_period: u64,
    max_command_age_secs: f64,
    model: Multirotor,
    ready: bool,
    aborted: bool,
    /// The multirotor's command guard (its age on the host clock).
    guard: CommandGuard,
    forwarded_stamp: f64,
    last_t: f64,
    link_error: Option<String>,
    waits_timed_out: u64,
    carrier_commands: u64,
    on_running: Box<dyn FnMut()>,
}

impl std::fmt::Debug for RemoteAgents {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RemoteAgents")
            .field("link", &self.link)
            .field("lockstep", &self.lockstep)
            .field("ready", &self.ready)
            .field("aborted", &self.aborted)
            .finish_non_exhaustive()
    }
}

fn invalid(field: &str, reason: String) -> HwRunError {
    HwRunError::Config(ConfigError::Invalid {
        field: field.into(),
        reason,
    })
}

/// Checks that the agents' schedule falls on the loop's trial periods as `run --hw` steps
/// them (trial period `k` at trial time `(k + 1) · period`, the multirotor in every one,
/// the platform in those with `k mod (its period / period) = 0`); returns the schedule
/// steps per control period.
fn steps_per_period(config: &HwTrialConfig, schedule: &Schedule) -> Result<u64, HwRunError> {
    let period = config.hw.control_period_secs;
    let dt = schedule.dt_secs;
    let n = (period / dt).round().max(1.0) as u64;
    if (n as f64 * dt - period).abs() > 1e-9 {
        return Err(invalid(
            "hw.control_period_secs",
            format!("must be a whole number of sim_dt_secs ({dt} s) with world --hw"),
        ));
    }
    let (mr, pf) = (AgentKind::Multirotor, AgentKind::Platform);
    let first = "with world --hw: the hardware loop's first trial period is at trial time \
                 one control period, where run --hw steps both agents, the platform first";
    if !schedule.is_due(mr, n) || schedule.last_due(mr, n - 1).is_some() {
        return Err(invalid(
            "multirotor.mpc.start_offset_secs",
            format!("must be one control period ({period} s) {first}"),
        ));
    }
    if schedule.next_due(mr, n + 1) != 2 * n {
        return Err(invalid(
            "multirotor.mpc.rate_hz",
            format!(
                "must be 1 / hw.control_period_secs = {} Hz with world --hw (the multirotor \
                 is commanded every control period)",
                1.0 / period
            ),
        ));
    }
    let pf_period = schedule.next_due(pf, n + 1) - n;
    if !schedule.is_due(pf, n) || !pf_period.is_multiple_of(n) {
        return Err(invalid(
            "platform.mpc.start_offset_secs",
            format!(
                "must be one control period ({period} s) {first}, and the platform's MPC \
                 period a whole number of control periods"
            ),
        ));
    }
    Ok(n)
}

impl RemoteAgents {
    /// Opens the world's session on `net` and checks the agents' schedule against the
    /// loop's periods. `timing` is lockstep only with the simulated rig; `on_running` is
    /// called once the agents are heard and the node enters its loop.
    ///
    /// # Errors
    /// [`HwRunError::Config`] naming a field the schedule needs changed,
    /// [`HwRunError::Agents`] if the session cannot be opened.
    pub fn new(
        config: &HwTrialConfig,
        net: &NetConfig,
        timing: Timing,
        on_running: Box<dyn FnMut()>,
    ) -> Result<Self, HwRunError> {
        config.validate()?;
        let tc = &config.trial;
        let schedule = Schedule::of(tc);
        let steps_per_period = steps_per_period(config, &schedule)?;
        let model = tc.multirotor.model.clone();
        let initial = Commands {
            u_m: model.hover_input(),
            u_s: [0.0; 2],
            stamp: [f64::NEG_INFINITY; 2],
        };
        let link = WorldLink::open(net, tc, timing, initial, Some(CommandLimits::of(tc)))
            .map_err(|e| HwRunError::Agents(Box::new(e)))?;
        Ok(Self {
            link,
            lockstep: matches!(timing, Timing::Lockstep { .. }),
            schedule,
            steps_per_period,
            max_command_age_secs: config.hw.max_command_age_secs,
            model,
            ready: false,
            aborted: false,
            guard: CommandGuard::new(
                matches!(timing, Timing::Lockstep { .. }),
                config.hw.control_period_secs,
                f64::NAN,
            ),
            forwarded_stamp: f64::NEG_INFINITY,
            last_t: 0.0,
            link_error: None,
            waits_timed_out: 0,
            carrier_commands: 0,
            on_running,
        })
    }

    /// What the node saw of the agents so far.
    #[must_use]
    pub fn report(&self) -> RemoteReport {
        RemoteReport {
            events: self.link.events().to_vec(),
            waits_timed_out: self.waits_timed_out,
            held_periods: self.guard.held(),
            commands_dropped: self.link.commands_dropped(),
            carrier_commands: self.carrier_commands,
            inbox: self.link.inbox_stats(),
        }
    }

    /// Remembers the first transport failure (raised as [`Fault::AgentLink`]).
    fn check<E: std::fmt::Display>(&mut self, r: Result<(), E>) {
        if let Err(e) = r
            && self.link_error.is_none()
        {
            self.link_error = Some(e.to_string());
        }
    }

    fn publish_period(&mut self, p: &TrialPeriod<'_>, i: u64, ts: f64) -> [bool; 2] {
        for (b, vehicle) in p.bodies.iter().zip([Vehicle::Multirotor, Vehicle::Carrier]) {
            let pose = Pose {
                vehicle,
                position_m: b.position_m,
                orientation_wxyz: b.orientation_wxyz,
                velocity_mps: b.velocity_mps,
            };
            let r = self.link.publish_pose(ts, pose);
            self.check(r);
        }
        let due = [AgentKind::Multirotor, AgentKind::Platform].map(|a| self.schedule.is_due(a, i));
        let dt = self.schedule.dt_secs;
        if self.lockstep {
            if due.contains(&true) {
                let r = self.link.publish_clock(i, ts, dt);
                self.check(r);
                if self.link.wait_for_commands(due, ts) {
                    self.waits_timed_out += 1;
                }
            }
        } else {
            let r = self.link.publish_clock(i, ts, dt);
            self.check(r);
            self.link.take(Duration::ZERO);
        }
        due
    }
}

const AGENT_NAMES: [&str; 2] = ["multirotor", "platform"];

impl Commander for RemoteAgents {
    fn ready(&mut self) -> Result<(), HwRunError> {
        if self.ready {
            return Ok(());
        }
        self.link
            .wait_for_agents()
            .map_err(|e| HwRunError::Agents(Box::new(e)))?;
        self.ready = true;
        (self.on_running)();
        Ok(())
    }

    fn watch(&mut self, _now: f64, t: Option<f64>) -> Option<Fault> {
        if let Some(t) = t {
            self.last_t = t;
        }
        self.link.take(Duration::ZERO);
        self.link.watch(self.last_t);
        let r = self.link.beat(self.last_t);
        self.check(r);
        if let Some(reason) = self.link_error.take() {
            return Some(Fault::AgentLink { reason });
        }
        if !self.ready || self.aborted {
            return None;
        }
        for (k, agent) in [AgentKind::Multirotor, AgentKind::Platform]
            .into_iter()
            .enumerate()
        {
            if !self.link.participating(agent) {
                let silent_secs = match self.link.status(agent) {
                    PeerStatus::Heard { age_secs, .. } | PeerStatus::Lost { age_secs } => age_secs,
                    PeerStatus::Unknown => f64::INFINITY,
                };
                return Some(Fault::AgentLost {
                    agent: AGENT_NAMES[k].into(),
                    silent_secs,
                });
            }
        }
        None
    }

    fn trial_period(&mut self, p: &TrialPeriod<'_>) -> PeriodCommands {
        if p.k == 0 {
            // Nothing is expected before the trial's first clock.
            self.guard.restart(p.now);
        }
        self.last_t = p.t;
        // Trial period k is at trial time (k + 1) · period.
        let i = (p.k + 1) * self.steps_per_period;
        // Lockstep: the agents' own step times; real time: the loop's trial time (the
        // agents measure their clock offset from it).
        let ts = if self.lockstep {
            self.schedule.time_secs(i)
        } else {
            p.t
        };
        let due = self.publish_period(p, i, ts);
        let c = *self.link.commands();
        // The multirotor: its command if fresh, else an altitude hold (never a descent).
        let u_m = self.guard.input(&self.model, p.x_m, &c, ts, p.now);
        // The carrier: each new command once (lockstep: in the platform's periods).
        let u_s = (c.stamp[1] > self.forwarded_stamp && (!self.lockstep || due[1])).then(|| {
            self.forwarded_stamp = c.stamp[1];
            self.carrier_commands += 1;
            c.u_s
        });

        let mut fault = self
            .link_error
            .take()
            .map(|reason| Fault::AgentLink { reason });
        let age = self.guard.age_secs(p.now);
        if fault.is_none() && age > self.max_command_age_secs {
            fault = Some(Fault::StaleCommand {
                agent: AGENT_NAMES[0].into(),
                age_secs: age,
            });
        }
        PeriodCommands {
            u_m,
            u_s,
            descent: false,
            fault,
        }
    }

    fn aborting(&mut self) {
        self.aborted = true;
        self.link.set_state(NodeState::Aborted);
    }

    fn finish(&mut self, _now: f64) -> AgentsSummary {
        let r = self.link.finish(self.last_t);
        if let Err(e) = r {
            tracing::warn!(error = %e, "the agents were not told the run is over");
        }
        AgentsSummary::default()
    }
}
