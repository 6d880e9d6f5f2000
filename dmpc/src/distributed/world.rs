//! The world's side of the distributed system: the guard on the multirotor's command
//! ([`CommandGuard`]), the command limits, the world's link to the agents ([`WorldLink`],
//! also the hardware node's), and the simulated world's process ([`run_world`]).

use std::time::Duration;

use serde::{Deserialize, Serialize};

use crate::agent::{LandingPhase, safe_altitude_input};
use crate::channel::AgentKind;
use crate::config::TrialConfig;
use crate::liveness::{Liveness, PeerStatus};
use crate::models::multirotor::NX as MR_NX;
use crate::net::{InboxStats, NetConfig, Node};
use crate::sim::{Schedule, Touchdown, TrialResult, TrialSeeds, World};
use crate::wire::{Clock, Command, NodeState, Payload, Pose, Role, TiltSample};

use super::link::{Link, Watch, wait_for};
use super::ros2_glue::{Ros2Config, Ros2Streams, ros_time_secs};
use super::types::{
    DistributedError, MULTIROTOR_NODE_ID, PLATFORM_NODE_ID, PeerEvent, Timing, participating,
    refuse_sea, role_of,
};

/// Real time: a multirotor command first seen longer ago than this many of its periods is
/// missing, and the multirotor holds instead ([`CommandGuard`]).
pub const FRESH_PERIODS: f64 = 1.5;

/// The world's guard on the multirotor's command (the simulated world in real time and
/// `dmpc-cli world --hw`). The newest command is *fresh* when, in lockstep, it is stamped
/// at the step's trial time `t` or later (`stamp ≥ t`) and, in real time, when it was
/// first seen (a new stamp) at most [`FRESH_PERIODS`] periods ago
/// (`now − seen ≤ 1.5 T`). A fresh command is applied; otherwise the multirotor holds the
/// altitude `z_h` it had when the commands stopped, level, no descent
/// ([`safe_altitude_input`] with `z_ref = z_h`, `vz_ref = 0`).
#[derive(Debug, Clone, PartialEq)]
pub struct CommandGuard {
    lockstep: bool,
    period_secs: f64,
    seen_stamp: f64,
    seen_at: f64,
    hold_z: Option<f64>,
    held: u64,
}

impl CommandGuard {
    /// A guard for the multirotor's period `period_secs` (s), nothing seen yet: the age
    /// counts from `now` (s, the caller's clock).
    #[must_use]
    pub fn new(lockstep: bool, period_secs: f64, now: f64) -> Self {
        Self {
            lockstep,
            period_secs,
            seen_stamp: f64::NEG_INFINITY,
            seen_at: now,
            hold_z: None,
            held: 0,
        }
    }

    /// Restarts the age from `now` (s): nothing was expected before.
    pub fn restart(&mut self, now: f64) {
        self.seen_at = now;
    }

    /// The input to apply at trial time `t_secs` and clock `now` (s) for the multirotor
    /// in state `x_m`, given the newest commands `c`.
    pub fn input(
        &mut self,
        model: &crate::models::Multirotor,
        x_m: &[f64; MR_NX],
        c: &Commands,
        t_secs: f64,
        now: f64,
    ) -> [f64; 3] {
        if c.stamp[0] > self.seen_stamp {
            self.seen_stamp = c.stamp[0];
            self.seen_at = now;
        }
        let fresh = c.stamp[0].is_finite()
            && if self.lockstep {
                c.stamp[0] >= t_secs
            } else {
                now - self.seen_at <= FRESH_PERIODS * self.period_secs
            };
        if fresh {
            self.hold_z = None;
            c.u_m
        } else {
            self.held += 1;
            let z = *self.hold_z.get_or_insert(x_m[2]);
            safe_altitude_input(model, x_m, z, 0.0)
        }
    }

    /// Seconds since the newest command was first seen (or since the start), at `now`.
    #[must_use]
    pub fn age_secs(&self, now: f64) -> f64 {
        now - self.seen_at
    }

    /// Calls of [`CommandGuard::input`] that held for want of a fresh command.
    #[must_use]
    pub fn held(&self) -> u64 {
        self.held
    }
}

/// The world keeps beating `finished` (from wall time `since`, s) until each agent has
/// either said it finished too (its heartbeat's state) or is not heard (silent for longer
/// than the timeout, or never), and at most `bound_secs`: an agent that missed every
/// beat so far still hears one, however congested the link, while it is alive.
fn finish_over(liveness: &Liveness, since: f64, now: f64, bound_secs: f64) -> bool {
    let done = |r: Role| match liveness.status(r, now) {
        PeerStatus::Heard { state, .. } => state == Some(NodeState::Finished),
        PeerStatus::Lost { .. } | PeerStatus::Unknown => true,
    };
    AGENT_ROLES.iter().all(|&r| done(r)) || now - since > bound_secs
}

/// One row of the world's trace.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TraceRow {
    /// Trial time, s.
    pub t_secs: f64,
    /// Multirotor position, m.
    pub multirotor_m: [f64; 3],
    /// Feet height above the pad surface below them, m.
    pub height_above_deck_m: f64,
    /// Carrier position `[x, y]`, m.
    pub carrier_m: [f64; 2],
    /// Pad tilt, deg.
    pub tilt_deg: f64,
}

/// What the world node saw of a trial.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WorldReport {
    /// The world's part of the trial's metrics (the agents' parts from their reports:
    /// [`merge`]).
    pub result: TrialResult,
    /// The world at 50 Hz of trial time.
    pub trace: Vec<TraceRow>,
    /// Agents lost and back.
    pub events: Vec<PeerEvent>,
    /// Lockstep waits for a command that ended at the timeout.
    pub waits_timed_out: u64,
    /// The trial times of those waits, s (each stalled the world for
    /// `peer_timeout_secs` of wall time).
    #[serde(default)]
    pub waits_timed_out_secs: Vec<f64>,
    /// Steps the carrier was stopped because the platform was lost.
    pub carrier_stopped_steps: u64,
    /// Steps the multirotor was held level because its agent was lost.
    pub multirotor_failsafe_steps: u64,
    /// Real time: steps the multirotor held its altitude because its newest command was
    /// stale ([`CommandGuard`]; 0 in lockstep).
    #[serde(default)]
    pub multirotor_held_steps: u64,
    /// The inbox's counters.
    pub inbox: InboxStats,
    /// Wall time of the trial loop, s.
    pub wall_secs: f64,
}

/// The newest command of each vehicle that a world node received, and its stamp.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Commands {
    /// The multirotor's `[φ_c, θ_c, T]` (rad, rad, m/s²).
    pub u_m: [f64; 3],
    /// The carrier's `(v, ω)` (m/s, rad/s).
    pub u_s: [f64; 2],
    /// The stamps (the agent's trial time, s) of `u_m` and `u_s`; −∞ before the first.
    pub stamp: [f64; 2],
}

/// The command ranges a world node accepts: a command with a non-finite value, or one
/// beyond these limits by more than [`COMMAND_TOLERANCE`], is dropped and counted
/// ([`WorldLink::commands_dropped`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CommandLimits {
    /// Largest |φ_c|, |θ_c|, rad.
    pub max_tilt_rad: f64,
    /// Thrust range `[T_min, T_max]`, m/s².
    pub thrust_mps2: [f64; 2],
    /// Largest |v| of the carrier, m/s.
    pub max_speed_mps: f64,
    /// Largest |ω| of the carrier, rad/s.
    pub max_turn_rate_rad_s: f64,
}

/// How far (absolute, in the command's unit) a command may exceed its limit and still
/// be accepted: the MPC's solutions meet their bounds to the solver's tolerance only.
pub const COMMAND_TOLERANCE: f64 = 1e-6;

impl CommandLimits {
    /// The models' input limits of `config` (MODEL.md §2.1, §2.2).
    #[must_use]
    pub fn of(config: &TrialConfig) -> Self {
        let m = &config.multirotor.model;
        let u = &config.platform.model;
        Self {
            max_tilt_rad: m.max_tilt_cmd_rad,
            thrust_mps2: m.thrust_range,
            max_speed_mps: u.max_speed,
            max_turn_rate_rad_s: u.max_turn_rate,
        }
    }

    fn within(v: f64, lo: f64, hi: f64) -> bool {
        v.is_finite() && v >= lo - COMMAND_TOLERANCE && v <= hi + COMMAND_TOLERANCE
    }

    /// Whether the multirotor's `[φ_c, θ_c, T]` is inside the limits.
    #[must_use]
    pub fn accepts_multirotor(&self, u: [f64; 3]) -> bool {
        let c = self.max_tilt_rad;
        Self::within(u[0], -c, c)
            && Self::within(u[1], -c, c)
            && Self::within(u[2], self.thrust_mps2[0], self.thrust_mps2[1])
    }

    /// Whether the carrier's `(v, ω)` is inside the limits.
    #[must_use]
    pub fn accepts_carrier(&self, u: [f64; 2]) -> bool {
        Self::within(u[0], -self.max_speed_mps, self.max_speed_mps)
            && Self::within(u[1], -self.max_turn_rate_rad_s, self.max_turn_rate_rad_s)
    }
}

/// A world node's side of the link (the simulated world's, [`run_world`], and a hardware
/// node's, `dmpc-cli world --hw`): its zenoh session and heartbeat, the agents' liveness
/// and their newest commands.
pub struct WorldLink {
    link: Link,
    commands: Commands,
    limits: Option<CommandLimits>,
    dropped: u64,
    watch: [Watch; 2],
    events: Vec<PeerEvent>,
    peer_timeout_secs: f64,
    startup_timeout_secs: f64,
}

impl std::fmt::Debug for WorldLink {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("WorldLink")
            .field("commands", &self.commands)
            .field("limits", &self.limits)
            .field("dropped", &self.dropped)
            .field("events", &self.events)
            .finish_non_exhaustive()
    }
}

/// The two agents in the order of [`WorldLink`]'s arrays.
const AGENT_ROLES: [Role; 2] = [Role::Multirotor, Role::Platform];

impl WorldLink {
    /// Opens the world's session (`net`'s id should be [`WORLD_NODE_ID`]); commands start
    /// as `initial`. With `limits`, out-of-range commands are dropped and counted.
    ///
    /// # Errors
    /// [`DistributedError::Net`] if the session cannot be opened.
    pub fn open(
        net: &NetConfig,
        config: &TrialConfig,
        timing: Timing,
        initial: Commands,
        limits: Option<CommandLimits>,
    ) -> Result<Self, DistributedError> {
        let net = &NetConfig {
            block_on_congestion: matches!(timing, Timing::Lockstep { .. }),
            ..net.clone()
        };
        Ok(Self {
            link: Link::open(net, Role::World, config)?,
            commands: initial,
            limits,
            dropped: 0,
            watch: AGENT_ROLES.map(Watch::new),
            events: Vec::new(),
            peer_timeout_secs: config.distributed.peer_timeout_secs,
            startup_timeout_secs: config.distributed.startup_timeout_secs,
        })
    }

    /// Beats `starting` until both agents are heard running (within the configuration's
    /// `distributed.startup_timeout_secs`), then `running`.
    ///
    /// # Errors
    /// [`DistributedError::Startup`] naming the agent not heard, or a transport failure.
    pub fn wait_for_agents(&mut self) -> Result<(), DistributedError> {
        wait_for(
            &mut self.link,
            &AGENT_ROLES,
            true,
            self.startup_timeout_secs,
        )?;
        self.link.set_state(NodeState::Running);
        Ok(())
    }

    /// Wall time since the session opened, s.
    #[must_use]
    pub fn wall(&self) -> f64 {
        self.link.wall()
    }

    /// Takes the commands that arrive within `timeout`, keeping each vehicle's newest.
    pub fn take(&mut self, timeout: Duration) {
        for (m, _) in self.link.poll(timeout) {
            match m.payload {
                Payload::Command(Command::Multirotor {
                    roll_rad,
                    pitch_rad,
                    thrust_mps2,
                    ..
                }) if m.sender_id == MULTIROTOR_NODE_ID => {
                    let u = [roll_rad, pitch_rad, thrust_mps2];
                    if self.limits.is_some_and(|l| !l.accepts_multirotor(u)) {
                        self.dropped += 1;
                        continue;
                    }
                    self.commands.u_m = u;
                    self.commands.stamp[0] = m.stamp_secs;
                }
                Payload::Command(Command::Carrier { v_mps, omega_rad_s })
                    if m.sender_id == PLATFORM_NODE_ID =>
                {
                    let u = [v_mps, omega_rad_s];
                    if self.limits.is_some_and(|l| !l.accepts_carrier(u)) {
                        self.dropped += 1;
                        continue;
                    }
                    self.commands.u_s = u;
                    self.commands.stamp[1] = m.stamp_secs;
                }
                _ => {}
            }
        }
    }

    /// Lockstep: waits until each agent due (`due`, multirotor then platform) that is
    /// participating has sent its command stamped `t_secs` or later, for at most
    /// `distributed.peer_timeout_secs` of wall time. Returns whether the wait timed out.
    pub fn wait_for_commands(&mut self, due: [bool; 2], t_secs: f64) -> bool {
        let wait_start = self.link.wall();
        loop {
            let pending = (0..2).any(|k| {
                due[k]
                    && self.commands.stamp[k] < t_secs
                    && participating(self.link.status(AGENT_ROLES[k]))
            });
            if !pending {
                return false;
            }
            if self.link.wall() - wait_start > self.peer_timeout_secs {
                return true;
            }
            // Keep beating: a wait is not a silence (the agents would count the world
            // lost after `peer_timeout_secs` of it).
            // (A transport failure shows at the next publication.)
            let _ = self.link.beat(t_secs);
            self.take(Duration::from_micros(500));
        }
    }

    /// The newest commands.
    #[must_use]
    pub fn commands(&self) -> &Commands {
        &self.commands
    }

    /// The newest commands, to override (a stopped carrier's command is never resumed).
    pub fn commands_mut(&mut self) -> &mut Commands {
        &mut self.commands
    }

    /// How the world sees an agent now.
    #[must_use]
    pub fn status(&self, agent: AgentKind) -> PeerStatus {
        self.link.status(role_of(agent))
    }

    /// Whether an agent is heard within the timeout and in its loop (running or holding).
    #[must_use]
    pub fn participating(&self, agent: AgentKind) -> bool {
        participating(self.status(agent))
    }

    /// Logs the agents lost and back at trial time `t_secs` ([`WorldLink::events`]).
    pub fn watch(&mut self, t_secs: f64) {
        for w in &mut self.watch {
            w.update(&self.link, t_secs, &mut self.events);
        }
    }

    /// Publishes a pose stamped `t_secs` (trial time).
    ///
    /// # Errors
    /// A transport failure.
    pub fn publish_pose(&mut self, t_secs: f64, pose: Pose) -> Result<(), DistributedError> {
        self.link.publish(t_secs, Payload::Pose(pose))
    }

    /// Publishes the clock of step `step` at trial time `t_secs`, step `dt_secs`.
    ///
    /// # Errors
    /// A transport failure.
    pub fn publish_clock(
        &mut self,
        step: u64,
        t_secs: f64,
        dt_secs: f64,
    ) -> Result<(), DistributedError> {
        self.link.publish(
            t_secs,
            Payload::Clock(Clock {
                step,
                t_secs,
                dt_secs,
            }),
        )
    }

    /// Publishes `payload` stamped `t_secs`.
    ///
    /// # Errors
    /// A transport failure.
    pub fn publish(&mut self, t_secs: f64, payload: Payload) -> Result<(), DistributedError> {
        self.link.publish(t_secs, payload)
    }

    /// The zenoh node (for the ROS 2 streams on its session).
    #[must_use]
    pub fn node(&self) -> &Node {
        &self.link.node
    }

    /// Sets the state the heartbeats announce (told at once when it changes).
    pub fn set_state(&mut self, state: NodeState) {
        self.link.set_state(state);
    }

    /// A heartbeat stamped `t_secs`, if one is due.
    ///
    /// # Errors
    /// A transport failure.
    pub fn beat(&mut self, t_secs: f64) -> Result<(), DistributedError> {
        self.link.beat(t_secs)
    }

    /// Beats `finished` every 20 ms until each agent has finished too or is not heard,
    /// for at most `distributed.startup_timeout_secs` ([`finish_over`]): the agents leave
    /// their loops.
    ///
    /// # Errors
    /// A transport failure.
    pub fn finish(&mut self, t_secs: f64) -> Result<(), DistributedError> {
        self.link.set_state(NodeState::Finished);
        let since = self.link.wall();
        loop {
            self.link.beat(t_secs)?;
            self.link.poll(Duration::from_millis(20));
            self.link.next_beat_secs = 0.0;
            let (l, now) = (&self.link.liveness, self.link.wall());
            if finish_over(l, since, now, self.startup_timeout_secs) {
                return Ok(());
            }
        }
    }

    /// The agents lost and back.
    #[must_use]
    pub fn events(&self) -> &[PeerEvent] {
        &self.events
    }

    /// Commands dropped for values out of range ([`CommandLimits`]).
    #[must_use]
    pub fn commands_dropped(&self) -> u64 {
        self.dropped
    }

    /// The inbox's counters (malformed messages, unknown senders).
    #[must_use]
    pub fn inbox_stats(&self) -> InboxStats {
        self.link.inbox.stats()
    }
}

/// Runs the simulated world as its own node until touchdown or the time limit;
/// `on_running` is called once the agents are heard and the clock starts.
///
/// # Errors
/// An invalid configuration, online learning (not distributed yet), a transport failure,
/// or agents not heard within the start-up timeout.
pub fn run_world(
    config: &TrialConfig,
    net: &NetConfig,
    timing: Timing,
    ros2: &Ros2Config,
    on_running: &mut dyn FnMut(),
) -> Result<WorldReport, DistributedError> {
    config.validate()?;
    refuse_sea(config)?;
    let online = config.strategy.uses_gp() && config.gp.online;
    let model = config.multirotor.model.clone();
    let initial = Commands {
        u_m: model.hover_input(),
        u_s: [0.0; 2],
        stamp: [f64::NEG_INFINITY; 2],
    };
    let mut link = WorldLink::open(net, config, timing, initial, None)?;
    let lockstep = matches!(timing, Timing::Lockstep { .. });
    let mut ros = Ros2Streams::open(link.node(), "dmpc_world", ros2, lockstep)?;
    link.wait_for_agents()?;
    on_running();

    let seeds = TrialSeeds::of(config);
    let mut world = World::new(config, &seeds)?;
    let schedule = Schedule::of(config);
    let dt = schedule.dt_secs;
    let agents = [AgentKind::Multirotor, AgentKind::Platform];
    let mut trace = Vec::new();
    let (mut carrier_stopped, mut multirotor_failsafe) = (0, 0);
    let mut waits_timed_out_secs = Vec::new();
    let mut touchdown: Option<Touchdown> = None;
    let mut end_step = schedule.steps;
    let wall0 = link.wall();
    let mr_period = schedule.period_secs(AgentKind::Multirotor);
    let mut guard = (!lockstep).then(|| CommandGuard::new(false, mr_period, wall0));

    for i in 0..schedule.steps {
        let t = schedule.time_secs(i);
        if schedule.senses(i) {
            for pose in world.sense().into_iter().flatten() {
                link.publish(t, Payload::Pose(pose))?;
                if let Some(r) = &mut ros {
                    r.pose(&pose, if lockstep { t } else { ros_time_secs() })?;
                }
            }
            if let Some(r) = &mut ros {
                r.clock(t)?;
            }
        }
        let due = agents.map(|a| schedule.is_due(a, i));
        // Lockstep: the clock steps the agents due now; real time: it only lets them
        // measure their offset, at the sensing rate.
        if (lockstep && due.contains(&true)) || (!lockstep && schedule.senses(i)) {
            link.publish_clock(i, t, dt)?;
        }
        match timing {
            Timing::Lockstep { .. } => {
                if link.wait_for_commands(due, t) {
                    waits_timed_out_secs.push(t);
                }
            }
            Timing::RealTime => link.take(Duration::ZERO),
        }
        // Online learning: the pad's own tilt measurement, after the agents' steps (the
        // in-process order), for both agents' maps.
        if online && schedule.samples_tilt(i) {
            let (q, tilt_sq) = world.measure_tilt();
            link.publish(
                t,
                Payload::TiltSample(TiltSample {
                    position_m: q,
                    t_wave_secs: world.t_wave_secs(t),
                    tilt_sq_rad2: tilt_sq,
                }),
            )?;
        }
        // Failsafes of the vehicles themselves.
        link.watch(t);
        let up = agents.map(|a| link.participating(a));
        if !up[1] {
            // The carrier's own command watchdog; a stale command is never resumed.
            link.commands_mut().u_s = [0.0; 2];
            carrier_stopped += 1;
        }
        // Real time: a stale command is not applied ([`CommandGuard`]); lockstep: the
        // world waited for it.
        let mut u_m_applied = match &mut guard {
            Some(g) => g.input(&model, &world.x_m, link.commands(), t, link.wall()),
            None => link.commands().u_m,
        };
        if !up[0] {
            u_m_applied = safe_altitude_input(&model, &world.x_m, world.x_m[2], 0.0);
            multirotor_failsafe += 1;
        }
        let u_s_applied = link.commands().u_s;
        link.beat(t)?;
        if schedule.samples(i) {
            let s = world.sample(t, [f64::NAN; 3], [f64::NAN; 2], LandingPhase::Approach);
            trace.push(TraceRow {
                t_secs: t,
                multirotor_m: [s.multirotor[0], s.multirotor[1], s.multirotor[2]],
                height_above_deck_m: s.height_above_deck_m,
                carrier_m: [s.platform[0], s.platform[1]],
                tilt_deg: s.tilt_deg,
            });
        }
        if let Some(td) = world.advance(t, &u_m_applied, &u_s_applied) {
            touchdown = Some(td);
            end_step = i + 1;
            break;
        }
        // Pace.
        let speed = match timing {
            Timing::Lockstep { speed } => speed,
            Timing::RealTime => 1.0,
        };
        if speed > 0.0 {
            let until = wall0 + (t + dt) / speed;
            while link.wall() < until {
                let left = Duration::from_secs_f64((until - link.wall()).max(0.0));
                link.take(left.min(Duration::from_millis(2)));
            }
        }
    }
    let wall_secs = link.wall() - wall0;
    link.finish(schedule.time_secs(end_step))?;
    Ok(WorldReport {
        result: world.result(touchdown.as_ref(), schedule.time_secs(end_step)),
        trace,
        events: link.events().to_vec(),
        waits_timed_out: waits_timed_out_secs.len() as u64,
        waits_timed_out_secs,
        carrier_stopped_steps: carrier_stopped,
        multirotor_failsafe_steps: multirotor_failsafe,
        multirotor_held_steps: guard.as_ref().map_or(0, CommandGuard::held),
        inbox: link.inbox_stats(),
        wall_secs,
    })
}

#[cfg(test)]
mod tests {
    use super::super::types::{node_id, test_message as msg};
    use super::*;

    /// A heartbeat of `role` in `state` at local time `wall`, into `l`.
    fn beat_into(l: &mut Liveness, role: Role, state: NodeState, wall: f64) {
        let m = msg(node_id(role), 1, 0.0, Payload::Heartbeat { role, state });
        l.heard(wall, &m);
    }

    #[test]
    fn the_world_beats_finished_until_each_agent_finished_or_went_silent() {
        // Both agents in their loops until 1.0 s; the world finishes at 1.0 s, and every
        // one of its beats is lost on the way to the multirotor.
        let mut l = Liveness::new(0.5);
        let mut wall = 0.0;
        while wall <= 1.0 {
            beat_into(&mut l, Role::Multirotor, NodeState::Running, wall);
            beat_into(&mut l, Role::Platform, NodeState::Running, wall);
            wall += 0.05;
        }
        let (since, bound) = (1.0, 30.0);
        beat_into(&mut l, Role::Platform, NodeState::Finished, 1.02);
        // The multirotor never heard it and still beats `running`: five beats over
        // 0.1 s are not the end.
        for k in 1..=4 {
            let w = 1.0 + 0.05 * f64::from(k);
            beat_into(&mut l, Role::Multirotor, NodeState::Running, w);
            assert!(!finish_over(&l, since, w + 0.01, bound), "over at {w}");
        }
        // It hears a beat and leaves.
        beat_into(&mut l, Role::Multirotor, NodeState::Finished, 1.21);
        assert!(finish_over(&l, since, 1.22, bound));

        // An agent that left without being heard to: over once it is silent for longer
        // than the timeout (its last `running` at 1.2 s).
        let mut silent = l.clone();
        beat_into(&mut silent, Role::Multirotor, NodeState::Running, 1.21);
        assert!(!finish_over(&silent, since, 1.70, bound));
        assert!(finish_over(&silent, since, 1.72, bound));

        // One that never hears the world: at most the bound.
        let mut deaf = l;
        let mut w = 1.21;
        while w < since + bound + 0.1 {
            beat_into(&mut deaf, Role::Multirotor, NodeState::Running, w);
            assert_eq!(finish_over(&deaf, since, w, bound), w - since > bound);
            w += 0.05;
        }
        assert!(finish_over(&deaf, since, w, bound));
        // A world whose agents are gone or never came: over at once.
        assert!(finish_over(&Liveness::new(0.5), since, since, bound));
    }

    #[test]
    #[allow(clippy::float_cmp)] // the same function of the same state: exact
    fn in_real_time_a_command_older_than_one_and_a_half_periods_becomes_the_hold() {
        let model = TrialConfig::default().multirotor.model;
        let mut x = [0.0; MR_NX];
        (x[2], x[3], x[5]) = (1.0, 0.2, -0.1);
        let u = [0.05, -0.04, 10.5];
        let mut c = Commands {
            u_m: u,
            u_s: [0.0; 2],
            stamp: [f64::NEG_INFINITY; 2],
        };
        let period = 0.02;
        let mut g = CommandGuard::new(false, period, 0.0);
        // Nothing yet: hold the altitude of now, 1.0 m.
        assert_eq!(
            g.input(&model, &x, &c, 0.0, 0.0),
            safe_altitude_input(&model, &x, 1.0, 0.0)
        );
        // A command stamped 0.01 s (the agent's clock), first seen at wall 0.012 s.
        c.stamp[0] = 0.01;
        assert_eq!(g.input(&model, &x, &c, 0.012, 0.012), u);
        assert_eq!(g.input(&model, &x, &c, 0.04, 0.012 + 1.4 * period), u);
        assert!((g.age_secs(0.012 + 1.4 * period) - 1.4 * period).abs() < 1e-12);
        // Older than 1.5 periods: the hold, at the altitude when the commands stopped.
        let late = 0.012 + 1.6 * period;
        assert_eq!(
            g.input(&model, &x, &c, late, late),
            safe_altitude_input(&model, &x, 1.0, 0.0)
        );
        let mut lower = x;
        lower[2] = 0.9;
        let hold = safe_altitude_input(&model, &lower, 1.0, 0.0);
        assert_eq!(g.input(&model, &lower, &c, 0.06, 0.06), hold);
        assert!(
            hold[2] > model.hover_input()[2],
            "climbs back to 1.0 m: {hold:?}"
        );
        assert_eq!(g.held(), 3);
        // A new command is applied at once, and the next hold latches afresh.
        c.stamp[0] = 0.05;
        assert_eq!(g.input(&model, &lower, &c, 0.07, 0.07), u);
        assert_eq!(
            g.input(&model, &lower, &c, 0.2, 0.2),
            safe_altitude_input(&model, &lower, 0.9, 0.0)
        );
        assert_eq!(g.held(), 4);

        // Lockstep: a command of this step is applied however long the wait was; one of
        // an earlier step (a timed-out wait) is not.
        let mut g = CommandGuard::new(true, period, 0.0);
        assert_eq!(g.input(&model, &x, &c, 0.05, 100.0), u);
        assert_eq!(
            g.input(&model, &x, &c, 0.07, 100.0),
            safe_altitude_input(&model, &x, 1.0, 0.0)
        );
    }
}
