//! The two agents and the simulated world as separate processes over zenoh (issue 7).
//!
//! Three nodes share one key prefix ([`crate::wire::Topic`]):
//!
//! | node | publishes | reads |
//! | --- | --- | --- |
//! | world ([`run_world`]) | `pose/multirotor`, `pose/carrier` (at the sensing rate), `clock`, `pad/tilt_sample` (online learning), `heartbeat/world` | `cmd/*`, heartbeats |
//! | multirotor ([`run_agent`]) | `goal/multirotor`, `cmd/multirotor`, `heartbeat/multirotor` | its pose, `goal/platform`, `clock`, `pad/tilt_sample`, heartbeats |
//! | platform ([`run_agent`]) | `goal/platform`, `cmd/carrier`, `heartbeat/platform` | its pose, `goal/multirotor`, `clock`, `pad/tilt_sample`, heartbeats |
//!
//! The agents exchange only goals, as in-process. The world is [`World`], the
//! simulator's own, or on the testbed the hardware node `dmpc-cli world --hw` (motion
//! capture in; the Crazyflie, the ground robot and the pad out; the hardware loop's
//! watchdogs and abort path), which uses the same world side of the link ([`WorldLink`])
//! and publishes the measured poses, the clock and heartbeats as [`run_world`] does, so
//! the same agent processes fly the real vehicles.
//!
//! ## Start
//! Every node beats `starting` until it has heard both others; the agents then beat
//! `running`, and the world starts its clock when both agents run. A node heard this way
//! has its subscriptions in place, so no message of the trial is lost to a late joiner.
//!
//! ## Lockstep
//! The world publishes the poses of a sensing step, then, on a step where an MPC runs,
//! the clock `(i, t_i, dt)`, and waits for the command stamped `t_i` of each agent due at
//! step `i`. An agent due at step `i` steps once it holds the poses of step
//! `last_sense(i)` and the peer's goal of its last due step (the platform's at or before
//! `i`, the multirotor's before `i`: the in-process order). Each goal goes through the
//! receiver's copy of the simulator's link model ([`crate::channel::SimChannel`], seeded
//! from the trial as in-process), on its stamp in trial time. So a lockstep run is the
//! in-process trial bit for bit, and latency and drops set in `[channel]` act exactly as
//! they do there. At the end, once the world beats `finished`, each agent still takes the
//! peer's goals of the trial's last steps before it leaves (`LoopState::leaves`): they
//! come peer to peer, a path that may be slower than the world's, and the in-process
//! trial counts every goal sent, so the link's counters are the in-process ones too.
//! Every wait is bounded by `distributed.peer_timeout_secs` of wall time; a node that is
//! lost is not waited for.
//!
//! ## Real time
//! The world integrates against the wall clock and applies the latest command of each
//! vehicle; the agents step on their own clocks at their rates, their trial time is the
//! world's clock shifted by a measured offset (the smallest `local − stamp` seen, so no
//! two machines' clocks are assumed equal), and received goals are stamped with their
//! local arrival time (relative ages only).
//!
//! ## Faults
//! - Liveness is judged on each node's own clock ([`Liveness`]): a node silent for longer
//!   than `peer_timeout_secs` is lost.
//! - The multirotor never starts or continues a descent on stale goals (the landing
//!   logic's `stale_after_secs`, MODEL.md §6); a lost platform's last goal is forgotten at
//!   once ([`MultirotorAgent::forget_peer_goal`]). With the platform lost it holds at the
//!   holding height; after `lost_peer_hold_secs` it lands in place or returns over its
//!   start, as `distributed.lost_peer` says.
//! - The platform stops its carrier while the multirotor is lost; the world stops the
//!   carrier when the platform is lost (the robot's own command watchdog) and levels the
//!   multirotor and holds its altitude when the multirotor is lost.
//! - A restarted agent is told by the new session in its messages ([`Heard::Rejoined`]);
//!   the transport judges each session's numbers on its own ([`crate::seq`]) and goals
//!   are renumbered on arrival for the landing logic's inbox, so the restarted agent's
//!   goals are taken at once and a forged number cannot shut out the real ones. Until the
//!   restarted agent is in its loop it is not waited for, and its first step does not
//!   wait for goals sent before it listened; the world beats while it waits for commands,
//!   so a wait is never taken for a silence.
//! - With online learning the world publishes the pad's tilt samples and each agent's copy
//!   of the map replays them, and the reconditioning, in step order.
//! - Messages from ids other than the three nodes', malformed ones, and numbers their
//!   stream refuses are dropped, counted and logged ([`Inbox`]); so are goals the landing
//!   logic's inbox rejects (outside the arena).
//!
//! The whole module is behind the `zenoh` feature.

use std::collections::VecDeque;
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};

use crate::agent::{
    LandingPhase, MultirotorAgent, PlatformAgent, safe_altitude_input, safe_hold_input,
};
use crate::channel::{AgentKind, Channel, ChannelStats, GoalMessage, SimChannel};
use crate::config::{LostPeerPolicy, TrialConfig};
use crate::liveness::{Heard, Liveness, PeerStatus};
use crate::models::multirotor::NX as MR_NX;
use crate::net::{Inbox, InboxStats, NetConfig, NetError, Node};
use crate::ros2::any::{AnyNode, CmdVel, Publisher, Rmw};
use crate::sim::{
    Agents, MapChoice, Outcome, Schedule, SimError, SolveTimeSummary, Touchdown, TrialResult,
    TrialSeeds, World, build_agents, carrier_state_of, multirotor_state_of,
};
use crate::tilt::GpMap;
use crate::wire::{Clock, Command, Message, NodeState, Payload, Pose, Role, TiltSample, Vehicle};

/// Real time: the longest an agent waits for the pose of a period due, as a fraction of
/// its period (a quarter: 5 ms of the multirotor's 20 ms).
pub const POSE_WAIT_FRACTION: f64 = 0.25;

/// Sender id of the multirotor's agent.
pub const MULTIROTOR_NODE_ID: u32 = 1;
/// Sender id of the platform's agent.
pub const PLATFORM_NODE_ID: u32 = 2;
/// Sender id of the world (simulator or hardware bridge).
pub const WORLD_NODE_ID: u32 = 3;

/// Why a node could not run.
#[derive(Debug, thiserror::Error)]
pub enum DistributedError {
    /// The transport failed.
    #[error(transparent)]
    Net(#[from] NetError),
    /// A ROS 2 stream could not be set up or used.
    #[error("ROS 2: {0}")]
    Ros2(crate::ros2::node::RosError),
    /// The trial could not be set up.
    #[error(transparent)]
    Sim(#[from] SimError),
    /// A node was not heard at start.
    #[error(
        "no {missing} node heard within {secs} s (is it running, with the same prefix, \
         and can the endpoints reach each other?)"
    )]
    Startup {
        /// The node.
        missing: &'static str,
        /// The wait, wall s.
        secs: f64,
    },
    /// The world fell silent.
    #[error("the world node has been silent for {secs:.1} s")]
    WorldLost {
        /// How long, wall s.
        secs: f64,
    },
}

// The ROS 2 error is part of the message, not a source (so an error chain does not print
// it twice).
impl From<crate::ros2::node::RosError> for DistributedError {
    fn from(e: crate::ros2::node::RosError) -> Self {
        DistributedError::Ros2(e)
    }
}

impl From<crate::config::ConfigError> for DistributedError {
    fn from(e: crate::config::ConfigError) -> Self {
        DistributedError::Sim(SimError::Config(e))
    }
}

/// The distributed system does not run at sea or on the vessel yet: the maps at sea follow
/// the simulated deck in-process, the processes do not carry the deck's measurements, and
/// the wire's carrier command and its limits ([`CommandLimits`]) are the unicycle's.
fn refuse_sea(config: &TrialConfig) -> Result<(), DistributedError> {
    let refused = |field: &str, reason: &str| {
        Err(DistributedError::Sim(SimError::Config(
            crate::config::ConfigError::Invalid {
                field: field.into(),
                reason: reason.into(),
            },
        )))
    };
    if config.sea.is_some() {
        return refused(
            "sea",
            "the distributed agents do not run at sea yet (run the trial in-process)",
        );
    }
    if config.platform.carrier != crate::config::CarrierKind::Unicycle {
        return refused(
            "platform.carrier",
            "the distributed system runs the unicycle carrier only (the vessel's [X, N] \
             commands have no wire form yet; run the trial in-process)",
        );
    }
    Ok(())
}

/// How the simulated world's time runs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Timing {
    /// Each step waits for the commands of the agents due at it: deterministic, the
    /// in-process trial bit for bit. `speed` caps the pace at that multiple of real time
    /// (0: as fast as the agents go).
    Lockstep {
        /// At most this many simulated seconds per wall second (0: no cap).
        speed: f64,
    },
    /// The world follows the wall clock; the agents step on their own clocks.
    RealTime,
}

/// ROS 2 copies of the streams ([`crate::ros2`]), as rmw_zenoh puts them on zenoh or
/// over DDS: a stock ROS 2 node in the same domain, on either middleware, lists the node
/// and its topics and echoes them.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Ros2Config {
    /// The middleware: rmw_zenoh (on this process's zenoh session) or DDS.
    pub rmw: Rmw,
    /// The ROS domain id.
    pub domain_id: u32,
    /// World: also publish each body's pose as `geometry_msgs/PoseStamped` (frame
    /// `world`) on the topics `{poses}/multirotor/pose` and `{poses}/carrier/pose`
    /// (`poses` a ROS namespace, e.g. `/lab`); in lockstep also `/clock`.
    pub poses: Option<String>,
    /// Platform: also publish the carrier's command on this topic (a Husky's `cmd_vel`),
    /// as `geometry_msgs/Twist`, or `TwistStamped` with `cmd_vel_stamped`.
    pub cmd_vel: Option<String>,
    /// Publish `cmd_vel` as `geometry_msgs/TwistStamped`.
    pub cmd_vel_stamped: bool,
}

/// The pose topic of `vehicle` under the namespace `ns`.
///
/// # Errors
/// A name ROS would refuse, naming `--ros2-poses`.
pub fn pose_topic(ns: &str, vehicle: Vehicle) -> Result<String, crate::ros2::names::NameError> {
    let ns = crate::ros2::names::topic("--ros2-poses", ns)?;
    crate::ros2::names::topic("--ros2-poses", &format!("{ns}/{}/pose", vehicle.name()))
}

/// The ROS 2 publishers of one process.
#[derive(Debug)]
pub struct Ros2Streams {
    _node: AnyNode,
    poses: Option<[Publisher<crate::ros2::cdr::PoseStamped>; 2]>,
    clock: Option<Publisher<crate::ros2::cdr::Clock>>,
    cmd_vel: Option<CmdVel>,
}

impl Ros2Streams {
    /// The node `name` on `config.rmw` (rmw_zenoh on `node`'s session, or DDS) with the
    /// publishers `config` asks for (`None` when it asks for none); `/clock` with
    /// `sim_clock`.
    ///
    /// # Errors
    /// A name ROS would refuse, or a declaration the middleware refuses.
    pub fn open(
        node: &Node,
        name: &str,
        config: &Ros2Config,
        sim_clock: bool,
    ) -> Result<Option<Self>, DistributedError> {
        if config.poses.is_none() && config.cmd_vel.is_none() {
            return Ok(None);
        }
        let mut ros = AnyNode::new(config.rmw, node.zenoh_session(), config.domain_id, name)?;
        let poses = match &config.poses {
            Some(ns) => {
                let mut p = |v| -> Result<_, DistributedError> {
                    let topic = pose_topic(ns, v).map_err(crate::ros2::node::RosError::from)?;
                    Ok(ros.publisher("--ros2-poses", &topic)?)
                };
                Some([p(Vehicle::Multirotor)?, p(Vehicle::Carrier)?])
            }
            None => None,
        };
        let clock = if sim_clock && poses.is_some() {
            Some(ros.publisher("/clock", "/clock")?)
        } else {
            None
        };
        let cmd_vel = match &config.cmd_vel {
            Some(topic) => Some(CmdVel::new(
                &mut ros,
                "--ros2-cmd-vel",
                topic,
                config.cmd_vel_stamped,
            )?),
            None => None,
        };
        Ok(Some(Ros2Streams {
            _node: ros,
            poses,
            clock,
            cmd_vel,
        }))
    }

    /// Publishes `pose` stamped `stamp_secs` (trial time in lockstep, the system clock
    /// otherwise).
    ///
    /// # Errors
    /// A transport failure.
    pub fn pose(&mut self, pose: &Pose, stamp_secs: f64) -> Result<(), DistributedError> {
        if let Some(p) = &mut self.poses {
            let i = usize::from(pose.vehicle == Vehicle::Carrier);
            p[i].publish(&crate::ros2::cdr::PoseStamped::from_pose(
                pose, stamp_secs, "world",
            ))?;
        }
        Ok(())
    }

    /// Publishes the sim time `t_secs` on `/clock` (if asked for).
    ///
    /// # Errors
    /// A transport failure.
    pub fn clock(&mut self, t_secs: f64) -> Result<(), DistributedError> {
        if let Some(c) = &mut self.clock {
            let (sec, nanosec) = crate::ros2::cdr::stamp(t_secs);
            c.publish(&crate::ros2::cdr::Clock { sec, nanosec })?;
        }
        Ok(())
    }

    /// Publishes the carrier's command (frame `base_link` when stamped).
    ///
    /// # Errors
    /// A transport failure.
    pub fn command(&mut self, command: &Command, stamp_secs: f64) -> Result<(), DistributedError> {
        if let (Some(p), Some(twist)) = (
            &mut self.cmd_vel,
            crate::ros2::cdr::Twist::from_command(command),
        ) {
            p.publish(twist, stamp_secs)?;
        }
        Ok(())
    }
}

/// The system clock in seconds since the Unix epoch (ROS time).
#[must_use]
pub fn ros_time_secs() -> f64 {
    #[allow(clippy::cast_precision_loss)]
    let ns = crate::ros2::node::system_time_ns() as f64;
    ns * 1e-9
}

/// The role of an agent.
#[must_use]
pub fn role_of(agent: AgentKind) -> Role {
    match agent {
        AgentKind::Multirotor => Role::Multirotor,
        AgentKind::Platform => Role::Platform,
    }
}

/// The sender id of a role.
#[must_use]
pub fn node_id(role: Role) -> u32 {
    match role {
        Role::Multirotor => MULTIROTOR_NODE_ID,
        Role::Platform => PLATFORM_NODE_ID,
        Role::World => WORLD_NODE_ID,
    }
}

/// The network configuration of `role`'s node: its id, and messages accepted from the
/// three nodes only.
#[must_use]
pub fn net_config(
    role: Role,
    prefix: &str,
    listen: Vec<String>,
    connect: Vec<String>,
    multicast_scouting: bool,
) -> NetConfig {
    NetConfig {
        prefix: prefix.to_owned(),
        node_id: node_id(role),
        accept_from: vec![MULTIROTOR_NODE_ID, PLATFORM_NODE_ID, WORLD_NODE_ID],
        listen,
        connect,
        multicast_scouting,
        block_on_congestion: false,
        tls: None,
        auth: None,
        insecure: false,
    }
}

fn other(agent: AgentKind) -> AgentKind {
    match agent {
        AgentKind::Multirotor => AgentKind::Platform,
        AgentKind::Platform => AgentKind::Multirotor,
    }
}

/// Heard within the timeout and in the loop (running, or holding safe).
fn participating(status: PeerStatus) -> bool {
    matches!(
        status,
        PeerStatus::Heard {
            state: Some(NodeState::Running | NodeState::Holding),
            ..
        }
    )
}

/// A change in how a node sees another.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PeerEvent {
    /// Trial time, s.
    pub t_secs: f64,
    /// Wall time since this node started, s.
    pub wall_secs: f64,
    /// The other node's role.
    pub node: String,
    /// `lost` or `rejoined`.
    pub event: String,
}

/// One node's zenoh session, inbox, liveness and heartbeat.
struct Link {
    node: Node,
    inbox: Inbox,
    buf: Vec<Message>,
    liveness: Liveness,
    start: Instant,
    next_beat_secs: f64,
    beat_period_secs: f64,
    role: Role,
    state: NodeState,
}

impl Link {
    fn open(net: &NetConfig, role: Role, config: &TrialConfig) -> Result<Self, DistributedError> {
        let node = Node::open(net)?;
        let inbox = node.subscribe_all()?;
        Ok(Link {
            node,
            inbox,
            buf: Vec::new(),
            liveness: Liveness::new(config.distributed.peer_timeout_secs),
            start: Instant::now(),
            next_beat_secs: 0.0,
            beat_period_secs: config.distributed.heartbeat_period_secs,
            role,
            state: NodeState::Starting,
        })
    }

    fn wall(&self) -> f64 {
        self.start.elapsed().as_secs_f64()
    }

    /// Waits up to `timeout` for messages; each with what it says about its sender.
    fn poll(&mut self, timeout: Duration) -> Vec<(Message, Heard)> {
        self.buf.clear();
        self.inbox.wait(timeout, &mut self.buf);
        let now = self.wall();
        self.buf
            .iter()
            .map(|m| (*m, self.liveness.heard(now, m)))
            .collect()
    }

    /// A heartbeat stamped `t_secs` if one is due.
    fn beat(&mut self, t_secs: f64) -> Result<(), DistributedError> {
        let now = self.wall();
        if now >= self.next_beat_secs {
            self.next_beat_secs = now + self.beat_period_secs;
            self.node.publish(
                t_secs,
                Payload::Heartbeat {
                    role: self.role,
                    state: self.state,
                },
            )?;
        }
        Ok(())
    }

    fn set_state(&mut self, state: NodeState) {
        if state != self.state {
            self.state = state;
            self.next_beat_secs = 0.0; // tell the others at once
        }
    }

    fn status(&self, role: Role) -> PeerStatus {
        self.liveness.status(role, self.wall())
    }

    fn publish(&mut self, t_secs: f64, payload: Payload) -> Result<(), DistributedError> {
        self.node.publish(t_secs, payload)?;
        Ok(())
    }
}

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

/// Tracks one other node's participation for the event log.
#[derive(Debug, Clone, Copy)]
struct Watch {
    role: Role,
    up: bool,
}

impl Watch {
    fn new(role: Role) -> Self {
        Watch { role, up: true }
    }

    /// Logs a change to lost (silent for longer than the timeout) or back, seen at trial
    /// time `t_secs`.
    fn update(&mut self, link: &Link, t_secs: f64, events: &mut Vec<PeerEvent>) -> bool {
        let up = matches!(link.status(self.role), PeerStatus::Heard { .. });
        if up != self.up {
            self.up = up;
            events.push(PeerEvent {
                t_secs,
                wall_secs: link.wall(),
                node: self.role.name().into(),
                event: if up { "rejoined" } else { "lost" }.into(),
            });
        }
        up
    }
}

/// Every node waits for the others at start: it beats `starting` until it has heard
/// all of `needed` (in `needed_state`, if given), within `startup_timeout_secs`.
fn wait_for(
    link: &mut Link,
    needed: &[Role],
    running: bool,
    timeout_secs: f64,
) -> Result<(), DistributedError> {
    loop {
        link.beat(0.0)?;
        link.poll(Duration::from_millis(5));
        let missing = needed.iter().find(|&&r| {
            let s = link.status(r);
            if running {
                !s.is_running()
            } else {
                !matches!(s, PeerStatus::Heard { .. })
            }
        });
        match missing {
            None => return Ok(()),
            Some(r) if link.wall() > timeout_secs => {
                return Err(DistributedError::Startup {
                    missing: r.name(),
                    secs: timeout_secs,
                });
            }
            Some(_) => {}
        }
    }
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

/// An agent's online map and the pad's samples not yet applied to it.
struct OnlineLearner {
    map: std::rc::Rc<GpMap>,
    samples: VecDeque<(u64, TiltSample)>,
    applied_through: Option<u64>,
    newest_stamp: f64,
}

impl OnlineLearner {
    /// A learner on `map`, no sample taken yet.
    fn new(map: std::rc::Rc<GpMap>) -> Self {
        Self {
            map,
            samples: VecDeque::new(),
            applied_through: None,
            newest_stamp: f64::NEG_INFINITY,
        }
    }

    /// Replays the simulator's learning of the steps before `step`: each step's sample
    /// (if it arrived), then the reconditioning, in step order.
    fn apply_before(&mut self, step: u64, schedule: &Schedule) {
        let first = self.applied_through.map_or(0, |k| k + 1);
        for k in first..step {
            while let Some(&(s, sample)) = self.samples.front() {
                if s > k {
                    break;
                }
                self.samples.pop_front();
                if s == k && schedule.samples_tilt(k) {
                    self.map
                        .observe(sample.position_m, sample.t_wave_secs, sample.tilt_sq_rad2);
                }
            }
            if schedule.reconditions(k) {
                // A rejected measurement only leaves the map as it was.
                let _ = self.map.recondition();
            }
        }
        if step > first {
            self.applied_through = Some(step - 1);
        }
    }
}

/// What an agent node saw of a trial.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AgentReport {
    /// Which agent.
    pub agent: AgentKind,
    /// Its solve times.
    pub solves: SolveTimeSummary,
    /// Descents abandoned (multirotor).
    pub aborts: u64,
    /// Why the multirotor gave up landing (it then held until the world ended the trial).
    #[serde(default)]
    pub gave_up: Option<crate::agent::GiveUp>,
    /// Periods in which the peer's goal was stale (multirotor).
    #[serde(default)]
    pub stale_goal_periods: u64,
    /// Trial time landing was first allowed, s (multirotor; NaN if never).
    #[serde(with = "crate::serde_nan::f64_nan")]
    pub landing_allowed_secs: f64,
    /// Trial times at which a descent started (multirotor).
    pub descents_started_secs: Vec<f64>,
    /// `(λ_w, λ_v)` (platform; NaN for the multirotor).
    #[serde(with = "crate::serde_nan::array_nan")]
    pub lambdas: [f64; 2],
    /// The modelled link into this agent (the `[channel]` model).
    pub link: ChannelStats,
    /// Goals the landing logic's inbox rejected.
    pub rejected: u64,
    /// The transport inbox's counters (malformed, unknown senders).
    pub inbox: InboxStats,
    /// The peer and the world lost and back.
    pub events: Vec<PeerEvent>,
    /// Periods stepped.
    pub steps: u64,
    /// Periods commanded by the lost-peer policy (multirotor: land or return) or stopped
    /// (platform) because the peer was lost.
    pub peer_lost_steps: u64,
    /// Lockstep waits for a pose or a goal that ended at the timeout.
    pub waits_timed_out: u64,
    /// Real time: periods that stepped on an older pose, the pose of the period not
    /// arrived within [`POSE_WAIT_FRACTION`] of the period.
    #[serde(default)]
    pub pose_waits_timed_out: u64,
    /// Times the peer's loop was heard under a new session (it restarted), from its
    /// heartbeats and goals only.
    #[serde(default)]
    pub peer_restarts: u64,
}

enum Me {
    Multirotor(Box<MultirotorAgent>),
    Platform(Box<PlatformAgent>),
}

fn forget_peer_goal(me: &mut Me) {
    match me {
        Me::Multirotor(a) => a.forget_peer_goal(),
        Me::Platform(a) => a.forget_peer_goal(),
    }
}

/// Hands the goals delivered by the modelled link to the agent's landing logic; each one
/// its inbox rejects (outside the arena, out of order) is logged.
fn receive_goals(me: &mut Me, goals: &mut Vec<GoalMessage>, log: &mut crate::net::RejectionLog) {
    for g in goals.drain(..) {
        let refused = match me {
            Me::Multirotor(a) => a.receive(&g).err().map(|why| ("platform", why)),
            Me::Platform(a) => a.receive(&g).err().map(|why| ("multirotor", why)),
        };
        if let Some((peer, why)) = refused {
            log.note("goal", || format!("{peer} goal {g:?}: {why:?}"));
        }
    }
}

/// An agent's session (blocking on congestion in lockstep: every message goes out) and
/// its ROS 2 streams, once the world and the peer are heard; it then beats `running`.
fn open_agent_link(
    kind: AgentKind,
    config: &TrialConfig,
    net: &NetConfig,
    lockstep: bool,
    ros2: &Ros2Config,
) -> Result<(Link, Option<Ros2Streams>), DistributedError> {
    let net = &NetConfig {
        block_on_congestion: lockstep,
        ..net.clone()
    };
    let mut link = Link::open(net, role_of(kind), config)?;
    let ros = match kind {
        AgentKind::Platform => Ros2Streams::open(&link.node, "dmpc_platform", ros2, false)?,
        AgentKind::Multirotor => None,
    };
    let peer_role = role_of(other(kind));
    let timeout_secs = config.distributed.startup_timeout_secs;
    wait_for(&mut link, &[Role::World, peer_role], false, timeout_secs)?;
    link.set_state(NodeState::Running);
    Ok((link, ros))
}

/// Runs one agent as its own node until the world finishes; `on_running` is called once
/// the world and the other agent are heard and the agent enters its loop.
///
/// # Errors
/// An invalid configuration, a trial that cannot be set up, a transport failure, the
/// others not heard at start, or the world silent for longer than the start-up timeout.
pub fn run_agent(
    kind: AgentKind,
    config: &TrialConfig,
    map_choice: &MapChoice,
    net: &NetConfig,
    timing: Timing,
    ros2: &Ros2Config,
    on_running: &mut dyn FnMut(),
) -> Result<AgentReport, DistributedError> {
    config.validate()?;
    refuse_sea(config)?;
    let d = &config.distributed;
    let Agents {
        multirotor,
        platform,
        gp_map,
        live_deck: _,
    } = build_agents(config, map_choice)?;
    // Online learning: this agent's copy of the map takes the pad's samples in step order.
    let mut learner = gp_map.filter(|_| config.gp.online).map(OnlineLearner::new);
    let mut me = match kind {
        AgentKind::Multirotor => Me::Multirotor(Box::new(multirotor)),
        AgentKind::Platform => Me::Platform(Box::new(platform)),
    };
    let peer_role = role_of(other(kind));
    let seeds = TrialSeeds::of(config);
    let mut link_in: SimChannel = seeds.channel_to(config, kind);
    let schedule = Schedule::of(config);
    let lockstep = matches!(timing, Timing::Lockstep { .. });
    let (mut link, mut ros) = open_agent_link(kind, config, net, lockstep, ros2)?;
    on_running();

    let mut report = AgentReport::new(kind);
    let mut heard = LoopState::new(kind, lockstep);
    let mut last_t = 0.0;
    let mut lost = LostPeer::default();
    let mut peer_watch = Watch::new(peer_role);
    let mut world_watch = Watch::new(Role::World);
    let mut inbox_buf: Vec<GoalMessage> = Vec::new();
    let mut goal_log = crate::net::RejectionLog::default();

    loop {
        heard.take(
            &mut link,
            &mut link_in,
            learner.as_mut(),
            &schedule,
            &mut report,
        );
        if heard.finished_wall.is_some() {
            // A peer that left may still have goals on the way.
            let peer_in = match link.status(peer_role) {
                PeerStatus::Heard {
                    state: Some(NodeState::Finished),
                    ..
                } => true,
                s => participating(s),
            };
            if heard.leaves(
                &schedule,
                peer_in,
                link.wall(),
                d.peer_timeout_secs,
                &mut report,
            ) {
                break;
            }
            link.beat(last_t)?;
            continue;
        }
        let peer_was_up = peer_watch.up;
        let peer_up = peer_watch.update(&link, last_t, &mut report.events);
        if heard.peer_restarting && participating(link.status(peer_role)) {
            heard.peer_restarting = false;
            heard.wait_goals_from = Some(heard.newest_clock_step + 1);
        }
        if peer_was_up && !peer_up {
            // Lost: nothing it said is acted on any more (no descent on stale goals).
            forget_peer_goal(&mut me);
        }
        if !world_watch.update(&link, last_t, &mut report.events)
            && let PeerStatus::Lost { age_secs } = link.status(Role::World)
            && age_secs > d.startup_timeout_secs
        {
            return Err(DistributedError::WorldLost { secs: age_secs });
        }

        // Which step to take now, if any.
        let step_at = if lockstep {
            heard.lockstep_step(
                &schedule,
                &link,
                peer_up,
                learner.as_ref(),
                d.peer_timeout_secs,
                &mut report,
            )
        } else {
            heard.real_time_step(&schedule, &link, &mut report)
        };

        if let (Some(t), Some((p, _))) = (step_at, heard.pose) {
            last_t = t;
            report.steps += 1;
            if let Some(l) = &mut learner {
                l.apply_before((t / schedule.dt_secs).round() as u64, &schedule);
            }
            link_in.receive(t, &mut inbox_buf);
            let peer_lost = !participating(link.status(peer_role));
            link.set_state(if peer_lost {
                NodeState::Holding
            } else {
                NodeState::Running
            });
            let period = Period {
                t_secs: t,
                pose: &p,
                peer_lost,
            };
            receive_goals(&mut me, &mut inbox_buf, &mut goal_log);
            match &mut me {
                Me::Multirotor(a) => {
                    let wave_offset_secs = seeds.wave_offset_secs;
                    multirotor_period(
                        a,
                        config,
                        wave_offset_secs,
                        &period,
                        &mut lost,
                        &mut link,
                        &mut report,
                    )?;
                }
                Me::Platform(a) => {
                    platform_period(a, &period, &mut link, ros.as_mut(), &mut report)?;
                }
            }
        }
        link.beat(last_t)?;
    }
    // The world beats `finished` until it hears this (or this agent's silence).
    link.set_state(NodeState::Finished);
    link.beat(last_t)?;

    report.finish(&me, &link_in, &link);
    Ok(report)
}

impl AgentReport {
    /// An empty report of `agent` (NaN where nothing happened yet).
    fn new(agent: AgentKind) -> Self {
        Self {
            agent,
            solves: SolveTimeSummary::default(),
            aborts: 0,
            gave_up: None,
            stale_goal_periods: 0,
            landing_allowed_secs: f64::NAN,
            descents_started_secs: Vec::new(),
            lambdas: [f64::NAN; 2],
            link: ChannelStats::default(),
            rejected: 0,
            inbox: InboxStats::default(),
            events: Vec::new(),
            steps: 0,
            peer_lost_steps: 0,
            peer_restarts: 0,
            waits_timed_out: 0,
            pose_waits_timed_out: 0,
        }
    }

    /// The agent's own counters, once its loop ended.
    fn finish(&mut self, me: &Me, link_in: &SimChannel, link: &Link) {
        match me {
            Me::Multirotor(a) => {
                self.solves = SolveTimeSummary::from_stats(a.stats());
                self.aborts = a.aborts();
                (self.gave_up, self.stale_goal_periods) = (a.gave_up(), a.stale_periods());
                self.rejected = a.inbox().rejected_out_of_order + a.inbox().rejected_outside;
            }
            Me::Platform(a) => {
                self.solves = SolveTimeSummary::from_stats(a.stats());
                let (w, v) = a.lambdas();
                self.lambdas = [w, v];
                self.rejected = a.inbox().rejected_out_of_order + a.inbox().rejected_outside;
            }
        }
        self.link = link_in.stats();
        self.inbox = link.inbox.stats();
    }
}

/// What an agent's loop has heard from the wire: its vehicle's newest pose, the peer's
/// goals and session, the world's clock (lockstep: the clock steps still to take; real
/// time: the offset of the world's clock) and when the world finished.
struct LoopState {
    kind: AgentKind,
    lockstep: bool,
    pose: Option<(Pose, f64)>,
    peer_goal_stamp: f64,
    clocks: VecDeque<(Clock, f64)>,
    /// Real time: the world's clock is `local wall − offset`.
    clock_offset: f64,
    next_due: u64,
    /// Real time: the step of the period due and the wall time it was found due, while
    /// its pose is awaited.
    real_time_due: Option<(u64, f64)>,
    /// Goals taken from the wire, numbered in arrival order for the landing logic's inbox.
    goals_taken: u64,
    /// Lockstep: the peer's goals of steps before this one are not waited for: the first
    /// clock step heard (earlier goals were sent before this agent listened: a restarted
    /// agent's first step), then the step after the newest clock heard when a restarted
    /// peer is back in its loop (it did not run the steps it missed).
    wait_goals_from: Option<u64>,
    newest_clock_step: u64,
    /// The peer restarted (its session changed) and has not been heard in its loop
    /// since: not waited for.
    peer_restarting: bool,
    peer_session: Option<u64>,
    /// The wall time the world's `finished` was first heard.
    finished_wall: Option<f64>,
}

impl LoopState {
    fn new(kind: AgentKind, lockstep: bool) -> Self {
        Self {
            kind,
            lockstep,
            pose: None,
            peer_goal_stamp: f64::NEG_INFINITY,
            clocks: VecDeque::new(),
            clock_offset: f64::INFINITY,
            next_due: 0,
            real_time_due: None,
            goals_taken: 0,
            wait_goals_from: None,
            newest_clock_step: 0,
            peer_restarting: false,
            peer_session: None,
            finished_wall: None,
        }
    }

    /// Takes the messages that arrive within 0.5 ms ([`LoopState::take_one`]).
    fn take(
        &mut self,
        link: &mut Link,
        link_in: &mut SimChannel,
        mut learner: Option<&mut OnlineLearner>,
        schedule: &Schedule,
        report: &mut AgentReport,
    ) {
        for (m, _) in link.poll(Duration::from_micros(500)) {
            let wall = link.wall();
            self.take_one(&m, wall, link_in, learner.as_deref_mut(), schedule, report);
        }
    }

    /// Takes one message, received at `wall` (s): a pose, the peer's goal (into
    /// `link_in`, the modelled link), the pad's tilt sample (into `learner`), the clock,
    /// or the world's "finished".
    fn take_one(
        &mut self,
        m: &Message,
        wall: f64,
        link_in: &mut SimChannel,
        learner: Option<&mut OnlineLearner>,
        schedule: &Schedule,
        report: &mut AgentReport,
    ) {
        let peer = other(self.kind);
        let peer_role = role_of(peer);
        let peer_id = node_id(peer_role);
        let my_vehicle = match self.kind {
            AgentKind::Multirotor => Vehicle::Multirotor,
            AgentKind::Platform => Vehicle::Carrier,
        };
        // A restart (a new session; not a peer back after a silence, which ran all
        // along) needs no reset of the goal inbox: goals are renumbered on arrival
        // (below), and the wire's numbers are judged per session by the transport.
        // Only what the peer's loop itself sends (its heartbeats and goals) tells its
        // session: a message this agent ignores (a command under the peer's id, seen
        // through the world's links) changes nothing, or it would stop the lockstep
        // waits for the peer's goals.
        let from_peer_loop = match m.payload {
            Payload::Heartbeat { role, .. } => role == peer_role,
            Payload::Goal { agent, .. } => agent == peer,
            _ => false,
        };
        if m.sender_id == peer_id && from_peer_loop {
            if self.peer_session.is_some_and(|s| s != m.session) {
                self.peer_restarting = true;
                report.peer_restarts += 1;
            }
            self.peer_session = Some(m.session);
        }
        match m.payload {
            Payload::Pose(p) if p.vehicle == my_vehicle && m.sender_id == WORLD_NODE_ID => {
                self.pose = Some((p, m.stamp_secs));
            }
            Payload::Goal { agent, .. } if agent == peer && m.sender_id == peer_id => {
                if let Some(mut g) = m.to_goal() {
                    self.peer_goal_stamp = self.peer_goal_stamp.max(m.stamp_secs);
                    if !self.lockstep {
                        g.stamp_secs = wall - self.clock_offset;
                    }
                    self.goals_taken += 1;
                    g.seq = self.goals_taken;
                    link_in.send(g.stamp_secs, g);
                }
            }
            Payload::TiltSample(sample) if m.sender_id == WORLD_NODE_ID => {
                if let Some(l) = learner {
                    let step = (m.stamp_secs / schedule.dt_secs).round() as u64;
                    l.samples.push_back((step, sample));
                    l.newest_stamp = l.newest_stamp.max(m.stamp_secs);
                }
            }
            Payload::Clock(c) if m.sender_id == WORLD_NODE_ID => {
                if self.lockstep {
                    self.wait_goals_from.get_or_insert(c.step);
                    self.newest_clock_step = self.newest_clock_step.max(c.step);
                    self.clocks.push_back((c, wall));
                } else {
                    self.clock_offset = self.clock_offset.min(wall - c.t_secs);
                }
            }
            Payload::Heartbeat {
                role: Role::World,
                state: NodeState::Finished,
            } if m.sender_id == WORLD_NODE_ID => {
                self.finished_wall.get_or_insert(wall);
            }
            _ => {}
        }
    }

    /// Lockstep: whether the peer's goal of its step `j` has been taken (or is not
    /// awaited: sent before this agent listened, or before a restarted peer was back).
    /// Zenoh delivers one publisher's messages in order, so every earlier goal has been
    /// taken too.
    fn has_peer_goal_of(&self, j: u64, schedule: &Schedule) -> bool {
        self.wait_goals_from.is_some_and(|f| j < f) || self.peer_goal_stamp >= schedule.time_secs(j)
    }

    /// Once the world finished, whether the agent may leave its loop (at wall time
    /// `wall`, s). In lockstep, not before it has taken the peer's goals of every step of
    /// the trial: those of the peer's last due step at or before the newest clock step
    /// heard, whose commands the world waited for before it finished. A goal the peer
    /// sent after this agent's last step reaches it by a path of its own (peer to
    /// peer), which may be slower than the world's "finished"; the in-process trial
    /// counts every goal sent, so the modelled link's `sent` and `dropped` are final only
    /// then. The wait ends early when the peer is not participating (`peer_in`) or is
    /// restarting, and after `timeout_secs` of wall time since "finished" (counted in
    /// `waits_timed_out`). In real time it leaves at once.
    fn leaves(
        &self,
        schedule: &Schedule,
        peer_in: bool,
        wall: f64,
        timeout_secs: f64,
        report: &mut AgentReport,
    ) -> bool {
        let Some(since) = self.finished_wall else {
            return false;
        };
        if !self.lockstep || !peer_in || self.peer_restarting || self.wait_goals_from.is_none() {
            return true;
        }
        let last = schedule.last_due(other(self.kind), self.newest_clock_step);
        if last.is_none_or(|j| self.has_peer_goal_of(j, schedule)) {
            return true;
        }
        if wall - since > timeout_secs {
            report.waits_timed_out += 1;
            return true;
        }
        false
    }

    /// Lockstep: the trial time of the next clock step due to this agent once it is ready
    /// (its pose of that step, the peer's goal it needs unless the peer is down or
    /// restarting, and the pad's samples of the steps before), or once
    /// `peer_timeout_secs` of wall time passed since the clock arrived (counted).
    fn lockstep_step(
        &mut self,
        schedule: &Schedule,
        link: &Link,
        peer_up: bool,
        learner: Option<&OnlineLearner>,
        peer_timeout_secs: f64,
        report: &mut AgentReport,
    ) -> Option<f64> {
        let kind = self.kind;
        while let Some(&(c, arrived)) = self.clocks.front() {
            if !schedule.is_due(kind, c.step) {
                self.clocks.pop_front();
                continue;
            }
            let pose_stamp = schedule.time_secs(schedule.last_sense(c.step));
            let pose_ok = self.pose.is_some_and(|(_, s)| s >= pose_stamp);
            let needed = match kind {
                AgentKind::Multirotor => schedule.last_due(AgentKind::Platform, c.step),
                AgentKind::Platform => c
                    .step
                    .checked_sub(1)
                    .and_then(|j| schedule.last_due(AgentKind::Multirotor, j)),
            };
            let goal_ok = !peer_up
                || self.peer_restarting
                || needed.is_none_or(|j| self.has_peer_goal_of(j, schedule));
            // The pad's samples of the steps before this one (taken after their steps).
            let samples_ok = learner.is_none_or(|l| {
                c.step.checked_sub(1).is_none_or(|j| {
                    l.newest_stamp >= schedule.time_secs(schedule.last_tilt_sample(j))
                })
            });
            let ready = pose_ok && goal_ok && samples_ok;
            let timed_out = link.wall() - arrived > peer_timeout_secs;
            if ready || timed_out {
                if !ready {
                    report.waits_timed_out += 1;
                }
                self.clocks.pop_front();
                return Some(c.t_secs);
            }
            return None;
        }
        None
    }

    /// Real time: the world's time now once a period of this agent is due by it (once the
    /// clock's offset is known) and the pose of that period is here: the pose measured on
    /// the last sensing step at or before the period's step, as in lockstep. The world
    /// sends it at that step, so it arrives a moment after the period is due, and an
    /// agent that stepped at once would often plan from the pose one sensing period older
    /// (seen on the hardware dry run, whose poses come at the multirotor's period: every
    /// other descent step planned from a state 20 ms old, and touchdowns reached
    /// 0.55 m/s against 0.37 m/s in lockstep). It waits for that pose at most
    /// [`POSE_WAIT_FRACTION`] of its period, then steps on the newest pose it has
    /// (counted in `pose_waits_timed_out`).
    fn real_time_step(
        &mut self,
        schedule: &Schedule,
        link: &Link,
        report: &mut AgentReport,
    ) -> Option<f64> {
        if !self.clock_offset.is_finite() {
            return None;
        }
        let wall = link.wall();
        let now = wall - self.clock_offset;
        let i_now = (now / schedule.dt_secs).floor().max(0.0) as u64;
        if self.next_due > i_now {
            return None;
        }
        let (i_due, due_wall) = *self.real_time_due.get_or_insert((i_now, wall));
        let sensed_secs = schedule.time_secs(schedule.last_sense(i_due));
        let pose_ok = self.pose.is_some_and(|(_, s)| s >= sensed_secs);
        let waited_out = wall - due_wall > POSE_WAIT_FRACTION * schedule.period_secs(self.kind);
        if !(pose_ok || waited_out) {
            return None;
        }
        if !pose_ok {
            report.pose_waits_timed_out += 1;
        }
        self.real_time_due = None;
        self.next_due = schedule.next_due(self.kind, i_now + 1);
        Some(now)
    }
}

/// One period of an agent's loop: its trial time, its vehicle's pose, and whether the
/// peer is lost.
struct Period<'a> {
    t_secs: f64,
    pose: &'a Pose,
    peer_lost: bool,
}

/// Since when the peer has been lost, and where the multirotor was then.
#[derive(Default)]
struct LostPeer {
    since: Option<f64>,
    point: Option<[f64; 3]>,
}

/// The multirotor's period: its solve, the lost-peer policy, its goal and its command.
fn multirotor_period(
    a: &mut MultirotorAgent,
    config: &TrialConfig,
    wave_offset_secs: f64,
    period: &Period<'_>,
    lost: &mut LostPeer,
    link: &mut Link,
    report: &mut AgentReport,
) -> Result<(), DistributedError> {
    let d = &config.distributed;
    let t = period.t_secs;
    let x = multirotor_state_of(period.pose);
    let before = a.phase();
    let dec = a.step(t, t + wave_offset_secs, &x);
    if dec.phase == LandingPhase::Descent && before == LandingPhase::Approach {
        report.descents_started_secs.push(t);
        if report.landing_allowed_secs.is_nan() {
            report.landing_allowed_secs = t;
        }
    }
    let mut input = dec.input;
    if period.peer_lost {
        let since = *lost.since.get_or_insert(t);
        let point = *lost.point.get_or_insert([x[0], x[1], x[2]]);
        if d.lost_peer != LostPeerPolicy::Hold && t - since >= d.lost_peer_hold_secs {
            input = lost_peer_input(config, &x, point, t - since);
            report.peer_lost_steps += 1;
        }
    } else {
        *lost = LostPeer::default();
    }
    link.node.publish_goal(&dec.message)?;
    link.publish(
        t,
        Payload::Command(Command::Multirotor {
            roll_rad: input[0],
            pitch_rad: input[1],
            yaw_rate_rad_s: 0.0,
            thrust_mps2: input[2],
        }),
    )
}

/// The platform's period: its solve (stopped while the peer is lost), its goal and its
/// command (with its ROS 2 copy).
fn platform_period(
    a: &mut PlatformAgent,
    period: &Period<'_>,
    link: &mut Link,
    ros2: Option<&mut Ros2Streams>,
    report: &mut AgentReport,
) -> Result<(), DistributedError> {
    let t = period.t_secs;
    let dec = a.step(t, &carrier_state_of(period.pose));
    let input = if period.peer_lost {
        report.peer_lost_steps += 1;
        [0.0; 2]
    } else {
        dec.input
    };
    link.node.publish_goal(&dec.message)?;
    let command = Command::Carrier {
        v_mps: input[0],
        omega_rad_s: input[1],
    };
    link.publish(t, Payload::Command(command))?;
    if let Some(r) = ros2 {
        r.command(&command, ros_time_secs())?;
    }
    Ok(())
}

/// The multirotor's command under the lost-peer policy once it has held for
/// `lost_peer_hold_secs` (`held_secs` after the platform was lost at `point`): `land`
/// descends in place at `land_speed_m_s` (a ramp of the altitude reference from the
/// holding height); `return` flies over the start position at the holding height; `hold`
/// (not called: the MPC holds) keeps the point. All through [`safe_hold_input`].
fn lost_peer_input(
    config: &TrialConfig,
    x: &[f64; MR_NX],
    point: [f64; 3],
    held_secs: f64,
) -> [f64; 3] {
    let d = &config.distributed;
    let mc = &config.multirotor;
    let z_hold = config.platform.deck_height_m + mc.holding_height_m + 0.02;
    match d.lost_peer {
        LostPeerPolicy::Hold => {
            safe_hold_input(&mc.model, x, Some([point[0], point[1]]), [z_hold, 0.0, 0.0])
        }
        LostPeerPolicy::Return => safe_hold_input(
            &mc.model,
            x,
            Some([mc.start_m[0], mc.start_m[1]]),
            [z_hold, 0.0, 0.0],
        ),
        LostPeerPolicy::Land => {
            let descended = d.land_speed_m_s * (held_secs - d.lost_peer_hold_secs).max(0.0);
            let z_ref = (z_hold - descended).max(-1.0);
            safe_hold_input(
                &mc.model,
                x,
                Some([point[0], point[1]]),
                [z_ref, -d.land_speed_m_s, 0.0],
            )
        }
    }
}

/// The trial's result from the three nodes' reports: the world's metrics with the
/// agents' solves, messages, aborts, the time landing was allowed and λ. The message
/// counters are the agents': `messages_rejected` their goal inboxes' rejections (stale,
/// out of order, outside the arena) and their transports' sequence rejections
/// (duplicates, replays, beyond the window), `messages_malformed` and
/// `messages_unknown_sender` what their transports dropped as such.
#[must_use]
pub fn merge(world: &WorldReport, multirotor: &AgentReport, platform: &AgentReport) -> TrialResult {
    let gave_up = multirotor
        .gave_up
        .filter(|_| world.result.outcome == Outcome::TimedOut);
    TrialResult {
        outcome: gave_up.map_or(world.result.outcome, |_| Outcome::GaveUp),
        gave_up,
        stale_goal_periods: multirotor.stale_goal_periods,
        landing_allowed_secs: multirotor.landing_allowed_secs,
        aborts: multirotor.aborts,
        multirotor_solves: multirotor.solves.clone(),
        platform_solves: platform.solves.clone(),
        messages_to_platform: platform.link,
        messages_to_multirotor: multirotor.link,
        messages_rejected: multirotor.rejected
            + platform.rejected
            + multirotor.inbox.rejected_seq
            + platform.inbox.rejected_seq,
        messages_malformed: multirotor.inbox.malformed + platform.inbox.malformed,
        messages_unknown_sender: multirotor.inbox.unknown_sender + platform.inbox.unknown_sender,
        platform_lambdas: platform.lambdas,
        ..world.result.clone()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_ros_error_is_printed_once_in_an_error_chain() {
        let e = DistributedError::from(crate::ros2::node::RosError::Middleware(
            "DDS is not built in".into(),
        ));
        assert_eq!(e.to_string(), "ROS 2: DDS is not built in");
        assert!(std::error::Error::source(&e).is_none());
    }

    /// A message from `sender_id` stamped `t`.
    fn msg(sender_id: u32, seq: u64, t: f64, payload: Payload) -> Message {
        Message {
            sender_id,
            session: 7,
            seq,
            stamp_secs: t,
            payload,
        }
    }

    fn multirotor_goal(seq: u64, t: f64) -> Message {
        let payload = Payload::Goal {
            agent: AgentKind::Multirotor,
            goal_m: [0.1, 0.2, 0.3],
            landing_possible: false,
        };
        msg(MULTIROTOR_NODE_ID, seq, t, payload)
    }

    fn finished(t: f64) -> Message {
        let payload = Payload::Heartbeat {
            role: Role::World,
            state: NodeState::Finished,
        };
        msg(WORLD_NODE_ID, 1, t, payload)
    }

    /// The platform's loop state fed, as in lockstep, the world's clocks of steps
    /// `0..=last` and the multirotor's goal of each of its due steps, except the goals of
    /// the steps after `goals_through`. Returns the state, its modelled link and the goals
    /// fed.
    fn platform_heard(
        schedule: &Schedule,
        last: u64,
        goals_through: u64,
    ) -> (LoopState, SimChannel, u64) {
        let config = TrialConfig::default();
        let mut link_in = TrialSeeds::of(&config).channel_to(&config, AgentKind::Platform);
        let mut heard = LoopState::new(AgentKind::Platform, true);
        let mut report = AgentReport::new(AgentKind::Platform);
        let mut goals = 0;
        for i in 0..=last {
            let t = schedule.time_secs(i);
            let due = [AgentKind::Multirotor, AgentKind::Platform].map(|a| schedule.is_due(a, i));
            if due.contains(&true) {
                let clock = Payload::Clock(Clock {
                    step: i,
                    t_secs: t,
                    dt_secs: schedule.dt_secs,
                });
                let m = msg(WORLD_NODE_ID, i + 1, t, clock);
                heard.take_one(&m, 0.0, &mut link_in, None, schedule, &mut report);
            }
            if due[0] && i <= goals_through {
                goals += 1;
                let m = multirotor_goal(goals, t);
                heard.take_one(&m, 0.0, &mut link_in, None, schedule, &mut report);
            }
        }
        (heard, link_in, goals)
    }

    /// The last step, at or before `i`, on which only the multirotor is due.
    fn multirotor_only_step(schedule: &Schedule, i: u64) -> u64 {
        (1..=i)
            .rev()
            .find(|&k| {
                schedule.is_due(AgentKind::Multirotor, k)
                    && !schedule.is_due(AgentKind::Platform, k)
            })
            .unwrap()
    }

    #[test]
    fn an_agent_leaves_only_with_every_goal_the_peer_sent_in_the_trial() {
        let schedule = Schedule::of(&TrialConfig::default());
        // The trial ends on a step where only the multirotor ran: its goal of that step
        // was never awaited by the platform, and here it arrives after the world's
        // "finished" (the multirotor's direct link slower than the world's).
        let last = multirotor_only_step(&schedule, 300);
        let before = schedule.last_due(AgentKind::Multirotor, last - 1).unwrap();
        let (mut heard, mut link_in, goals) = platform_heard(&schedule, last, before);
        let mut report = AgentReport::new(AgentKind::Platform);
        let t_end = schedule.time_secs(last + 1);
        heard.take_one(
            &finished(t_end),
            10.0,
            &mut link_in,
            None,
            &schedule,
            &mut report,
        );
        assert_eq!(link_in.stats().sent, goals);
        assert!(!heard.leaves(&schedule, true, 10.0, 0.5, &mut report));
        assert!(!heard.leaves(&schedule, true, 10.4, 0.5, &mut report));
        // The last goal arrives: now every goal the multirotor sent is counted.
        let m = multirotor_goal(goals + 1, schedule.time_secs(last));
        heard.take_one(&m, 10.4, &mut link_in, None, &schedule, &mut report);
        assert!(heard.leaves(&schedule, true, 10.4, 0.5, &mut report));
        let expected = (0..=last)
            .filter(|&i| schedule.is_due(AgentKind::Multirotor, i))
            .count() as u64;
        assert_eq!(link_in.stats().sent, expected);
        assert_eq!(expected, goals + 1);
        assert_eq!(report.waits_timed_out, 0);
    }

    #[test]
    fn an_agent_waits_for_the_peers_last_goal_at_most_the_peer_timeout() {
        let schedule = Schedule::of(&TrialConfig::default());
        let last = multirotor_only_step(&schedule, 300);
        let before = schedule.last_due(AgentKind::Multirotor, last - 1).unwrap();
        let (mut heard, mut link_in, _) = platform_heard(&schedule, last, before);
        let mut report = AgentReport::new(AgentKind::Platform);
        assert!(!heard.leaves(&schedule, true, 10.0, 0.5, &mut report));
        heard.take_one(
            &finished(1.0),
            10.0,
            &mut link_in,
            None,
            &schedule,
            &mut report,
        );
        // The goal never comes: the agent leaves once 0.5 s of wall time have passed
        // since "finished", and counts a timed-out wait.
        assert!(!heard.leaves(&schedule, true, 10.5, 0.5, &mut report));
        assert_eq!(report.waits_timed_out, 0);
        assert!(heard.leaves(&schedule, true, 10.51, 0.5, &mut report));
        assert_eq!(report.waits_timed_out, 1);
        // A peer out of the loop, or restarting, is not waited for.
        let mut report = AgentReport::new(AgentKind::Platform);
        assert!(heard.leaves(&schedule, false, 10.0, 0.5, &mut report));
        heard.peer_restarting = true;
        assert!(heard.leaves(&schedule, true, 10.0, 0.5, &mut report));
        assert_eq!(report.waits_timed_out, 0);
    }

    #[test]
    fn with_every_goal_taken_or_in_real_time_an_agent_leaves_at_finished() {
        let schedule = Schedule::of(&TrialConfig::default());
        let last = multirotor_only_step(&schedule, 300);
        let (mut heard, mut link_in, goals) = platform_heard(&schedule, last, last);
        let mut report = AgentReport::new(AgentKind::Platform);
        heard.take_one(
            &finished(1.0),
            10.0,
            &mut link_in,
            None,
            &schedule,
            &mut report,
        );
        assert!(heard.leaves(&schedule, true, 10.0, 0.5, &mut report));
        assert_eq!(link_in.stats().sent, goals);
        let mut real_time = LoopState::new(AgentKind::Platform, false);
        assert!(!real_time.leaves(&schedule, true, 10.0, 0.5, &mut report));
        real_time.take_one(
            &finished(1.0),
            10.0,
            &mut link_in,
            None,
            &schedule,
            &mut report,
        );
        assert!(real_time.leaves(&schedule, true, 10.0, 0.5, &mut report));
        assert_eq!(report.waits_timed_out, 0);
    }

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
