//! What every node of the distributed system shares: the nodes' sender ids, the error
//! type, how the world's time runs ([`Timing`]), a role's network configuration and the
//! log of peers lost and back ([`PeerEvent`]). A leaf: no other file of the module is
//! imported here.

use serde::{Deserialize, Serialize};

use crate::channel::AgentKind;
use crate::config::TrialConfig;
use crate::liveness::PeerStatus;
use crate::net::{NetConfig, NetError};
use crate::sim::SimError;
#[cfg(test)]
use crate::wire::{Message, Payload};
use crate::wire::{NodeState, Role};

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
pub(super) fn refuse_sea(config: &TrialConfig) -> Result<(), DistributedError> {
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

pub(super) fn other(agent: AgentKind) -> AgentKind {
    match agent {
        AgentKind::Multirotor => AgentKind::Platform,
        AgentKind::Platform => AgentKind::Multirotor,
    }
}

/// Heard within the timeout and in the loop (running, or holding safe).
pub(super) fn participating(status: PeerStatus) -> bool {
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

#[cfg(test)]
/// A message from `sender_id` stamped `t` (session 7), for the module's tests.
pub(super) fn test_message(sender_id: u32, seq: u64, t: f64, payload: Payload) -> Message {
    Message {
        sender_id,
        session: 7,
        seq,
        stamp_secs: t,
        payload,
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
}
