//! Which other nodes are alive, judged on this node's own clock.
//!
//! Machines' clocks are not assumed equal: a message's stamp is never compared with the
//! local clock. A peer is *heard* when any of its messages arrives, at the local arrival
//! time, and *lost* when nothing has arrived for longer than the timeout. Heartbeats
//! ([`Payload::Heartbeat`]) carry the peer's role and state. A peer has *rejoined* when
//! it is heard again after being lost, or when its messages carry another session
//! (the random number drawn once per run of a node, in every message's header)
//! than before: it restarted. Late, duplicated and replayed messages never reach this
//! far: the transport's inbox refuses numbers its stream has passed ([`crate::seq`]).

use std::collections::HashMap;

use crate::wire::{Message, NodeState, Payload, Role};

/// What one arrival says about its sender.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Heard {
    /// A message from a known or first-seen peer, in its session.
    Fresh,
    /// The peer restarted (a new session) or came back after being lost.
    Rejoined,
}

/// A peer as last heard.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Peer {
    /// Its role (from its last heartbeat; `None` before the first).
    pub role: Option<Role>,
    /// Local arrival time of its last message, s.
    pub last_heard_secs: f64,
    /// The session of its last message.
    pub session: u64,
    /// Its state from its last heartbeat.
    pub state: Option<NodeState>,
    /// Times it rejoined.
    pub rejoins: u64,
}

/// How a role's node stands now.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PeerStatus {
    /// Never heard.
    Unknown,
    /// Heard within the timeout, in this state (`None` before its first heartbeat).
    Heard {
        /// Seconds since its last message arrived.
        age_secs: f64,
        /// Its state.
        state: Option<NodeState>,
    },
    /// Silent for longer than the timeout.
    Lost {
        /// Seconds since its last message arrived.
        age_secs: f64,
    },
}

impl PeerStatus {
    /// Heard within the timeout and running: what a descent needs of the platform.
    #[must_use]
    pub fn is_running(&self) -> bool {
        matches!(
            self,
            PeerStatus::Heard {
                state: Some(NodeState::Running),
                ..
            }
        )
    }
}

/// The peers of one node, by sender id.
#[derive(Debug, Clone)]
pub struct Liveness {
    timeout_secs: f64,
    peers: HashMap<u32, Peer>,
}

impl Liveness {
    /// Peers are lost after `timeout_secs` of silence.
    #[must_use]
    pub fn new(timeout_secs: f64) -> Self {
        Liveness {
            timeout_secs,
            peers: HashMap::new(),
        }
    }

    /// Records the arrival of `msg` at local time `now_secs`.
    pub fn heard(&mut self, now_secs: f64, msg: &Message) -> Heard {
        let timeout = self.timeout_secs;
        let peer = self.peers.entry(msg.sender_id).or_insert(Peer {
            role: None,
            last_heard_secs: f64::NEG_INFINITY,
            session: msg.session,
            state: None,
            rejoins: 0,
        });
        let first = peer.last_heard_secs == f64::NEG_INFINITY;
        let was_lost = now_secs - peer.last_heard_secs > timeout;
        let verdict = if !first && (was_lost || msg.session != peer.session) {
            peer.rejoins += 1;
            Heard::Rejoined
        } else {
            Heard::Fresh
        };
        peer.session = msg.session;
        peer.last_heard_secs = now_secs;
        if let Payload::Heartbeat { role, state } = msg.payload {
            peer.role = Some(role);
            peer.state = Some(state);
        }
        verdict
    }

    /// The most recently heard node of `role` at local time `now_secs`.
    #[must_use]
    pub fn status(&self, role: Role, now_secs: f64) -> PeerStatus {
        let newest = self
            .peers
            .values()
            .filter(|p| p.role == Some(role))
            .max_by(|a, b| a.last_heard_secs.total_cmp(&b.last_heard_secs));
        match newest {
            None => PeerStatus::Unknown,
            Some(p) => {
                let age_secs = now_secs - p.last_heard_secs;
                if age_secs > self.timeout_secs {
                    PeerStatus::Lost { age_secs }
                } else {
                    PeerStatus::Heard {
                        age_secs,
                        state: p.state,
                    }
                }
            }
        }
    }

    /// The peer with sender id `id`.
    #[must_use]
    pub fn peer(&self, id: u32) -> Option<&Peer> {
        self.peers.get(&id)
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::float_cmp)]
mod tests {
    use super::*;
    use crate::channel::AgentKind;

    fn beat(id: u32, session: u64, stamp: f64, state: NodeState) -> Message {
        Message {
            sender_id: id,
            session,
            seq: 1,
            stamp_secs: stamp,
            payload: Payload::Heartbeat {
                role: Role::Platform,
                state,
            },
        }
    }
    #[test]
    fn ages_come_from_the_local_clock_only() {
        let mut l = Liveness::new(0.5);
        assert_eq!(l.status(Role::Platform, 0.0), PeerStatus::Unknown);
        // The sender's clock is 1000 s ahead: irrelevant.
        assert_eq!(
            l.heard(10.0, &beat(2, 1, 1010.0, NodeState::Running)),
            Heard::Fresh
        );
        assert_eq!(
            l.status(Role::Platform, 10.2),
            PeerStatus::Heard {
                age_secs: 10.2 - 10.0,
                state: Some(NodeState::Running)
            }
        );
        assert!(l.status(Role::Platform, 10.2).is_running());
        assert!(matches!(
            l.status(Role::Platform, 10.6),
            PeerStatus::Lost { .. }
        ));
        assert!(!l.status(Role::Platform, 10.6).is_running());
        // Any message refreshes; a holding peer is heard but not running.
        let goal = Message {
            sender_id: 2,
            session: 1,
            seq: 7,
            stamp_secs: 0.0,
            payload: Payload::Goal {
                agent: AgentKind::Platform,
                goal_m: [0.0; 3],
                landing_possible: false,
            },
        };
        assert_eq!(l.heard(10.4, &goal), Heard::Fresh);
        assert!(l.status(Role::Platform, 10.8).is_running());
        l.heard(10.9, &beat(2, 1, 0.0, NodeState::Holding));
        assert!(!l.status(Role::Platform, 11.0).is_running());
    }

    #[test]
    fn a_new_session_or_a_silence_is_a_rejoin() {
        let mut l = Liveness::new(0.5);
        for k in 1..=5 {
            assert_eq!(
                l.heard(0.1 * f64::from(k), &beat(2, 7, 0.0, NodeState::Running)),
                Heard::Fresh
            );
        }
        // Killed at 0.5 s, restarted at 2 s: silent for longer than the timeout, and a
        // new session.
        assert!(matches!(
            l.status(Role::Platform, 1.5),
            PeerStatus::Lost { .. }
        ));
        assert_eq!(
            l.heard(2.0, &beat(2, 8, 0.0, NodeState::Starting)),
            Heard::Rejoined
        );
        assert_eq!(
            l.heard(2.1, &beat(2, 8, 0.0, NodeState::Running)),
            Heard::Fresh
        );
        assert_eq!(l.peer(2).unwrap().rejoins, 1);
        assert!(l.status(Role::Platform, 2.2).is_running());
        // A restart faster than the timeout: told by the session alone, whatever state
        // or number its first heartbeat has.
        assert_eq!(
            l.heard(2.3, &beat(2, 9, 0.0, NodeState::Running)),
            Heard::Rejoined
        );
        assert_eq!(l.peer(2).unwrap().session, 9);
        // Back after a silence in the same session (a partition): rejoined too.
        assert_eq!(
            l.heard(3.0, &beat(2, 9, 0.0, NodeState::Running)),
            Heard::Rejoined
        );
        assert_eq!(l.peer(2).unwrap().rejoins, 3);
    }
}
