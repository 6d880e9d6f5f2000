//! The two agents and the simulated world as separate processes over zenoh.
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
//!
//! ## Files
//! - [`types`]: what every node shares: the node ids, [`DistributedError`], [`Timing`],
//!   the network configuration of a role, [`PeerEvent`] (a leaf: it imports no other file
//!   of this module).
//! - [`link`]: one node's session, inbox, liveness and heartbeat, and the start-up wait.
//! - [`ros2_glue`]: the ROS 2 copies of the streams.
//! - [`world`]: the world's side ([`WorldLink`], [`CommandGuard`]) and the simulated
//!   world's process ([`run_world`]).
//! - [`agent`]: an agent's process ([`run_agent`]): its loop state, its periods and the
//!   lost-peer policy.
//!
//! Only this file imports them all; none imports this file back.

mod agent;
mod link;
mod ros2_glue;
mod types;
mod world;

pub use agent::{AgentReport, POSE_WAIT_FRACTION, run_agent};
pub use ros2_glue::{Ros2Config, Ros2Streams, pose_topic, ros_time_secs};
pub use types::{
    DistributedError, MULTIROTOR_NODE_ID, PLATFORM_NODE_ID, PeerEvent, Timing, WORLD_NODE_ID,
    net_config, node_id, role_of,
};
pub use world::{
    COMMAND_TOLERANCE, CommandGuard, CommandLimits, Commands, FRESH_PERIODS, TraceRow, WorldLink,
    WorldReport, run_world,
};

use crate::sim::{Outcome, TrialResult};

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
