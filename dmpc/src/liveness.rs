//! Which other nodes are alive, judged on this node's own clock (issue 7).
//!
//! Machines' clocks are not assumed equal: a message's stamp is never compared with the
//! local clock. A peer is *heard* when any of its messages arrives, at the local arrival
//! time, and *lost* when nothing has arrived for longer than the timeout. Heartbeats
//! ([`Payload::Heartbeat`]) carry the peer's role and state and their own sequence
//! numbers, which tell a restarted peer (its numbers start again at 1) from a late
//! duplicate: a heartbeat numbered at or below the last one is old, unless the peer had
//! been lost, the number fell by more than [`RESTART_SEQ_GAP`], or the heartbeat says
//! `Starting` after others that did not (a node is only starting right after it starts),
//! in which case the peer has *rejoined*.

use std::collections::HashMap;

use crate::wire::{Message, NodeState, Payload, Role};

/// A heartbeat number this far below the last one is a restart, not a late message.
pub const RESTART_SEQ_GAP: u64 = 1000;

/// What one arrival says about its sender.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Heard {
    /// A new or newer message from a known or first-seen peer.
    Fresh,
    /// The peer restarted (or came back after being lost) and starts a new sequence.
    Rejoined,
    /// A heartbeat at or below the last number: late or duplicated, ignored.
    Old,
}

/// A peer as last heard.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Peer {
    /// Its role (from its last heartbeat; `None` before the first).
    pub role: Option<Role>,
    /// Local arrival time of its last message, s.
    pub last_heard_secs: f64,
    /// Its last heartbeat number.
    pub last_heartbeat_seq: u64,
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
            last_heartbeat_seq: 0,
            state: None,
            rejoins: 0,
        });
        let was_lost = now_secs - peer.last_heard_secs > timeout;
        let first = peer.last_heard_secs == f64::NEG_INFINITY;
        let verdict = match msg.payload {
            Payload::Heartbeat { role, state } => {
                let verdict = if msg.seq > peer.last_heartbeat_seq {
                    Heard::Fresh
                } else if (was_lost && !first)
                    || peer.last_heartbeat_seq - msg.seq > RESTART_SEQ_GAP
                    || (state == NodeState::Starting && peer.state != Some(NodeState::Starting))
                {
                    peer.rejoins += 1;
                    Heard::Rejoined
                } else {
                    return Heard::Old;
                };
                peer.role = Some(role);
                peer.state = Some(state);
                peer.last_heartbeat_seq = msg.seq;
                verdict
            }
            _ if was_lost && !first => {
                // Back after a silence: its heartbeats may number from 1 again.
                peer.rejoins += 1;
                peer.last_heartbeat_seq = 0;
                Heard::Rejoined
            }
            _ => Heard::Fresh,
        };
        peer.last_heard_secs = now_secs;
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

    fn beat(id: u32, seq: u64, stamp: f64, state: NodeState) -> Message {
        Message {
            sender_id: id,
            seq,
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
        l.heard(10.9, &beat(2, 2, 0.0, NodeState::Holding));
        assert!(!l.status(Role::Platform, 11.0).is_running());
    }

    #[test]
    fn late_heartbeats_are_old_and_a_restart_rejoins() {
        let mut l = Liveness::new(0.5);
        for seq in 1..=5 {
            assert_eq!(
                l.heard(0.1 * seq as f64, &beat(2, seq, 0.0, NodeState::Running)),
                Heard::Fresh
            );
        }
        // A duplicate and a late one while the peer is alive: old, ignored.
        assert_eq!(
            l.heard(0.55, &beat(2, 5, 0.0, NodeState::Aborted)),
            Heard::Old
        );
        assert_eq!(
            l.heard(0.56, &beat(2, 3, 0.0, NodeState::Aborted)),
            Heard::Old
        );
        assert_eq!(l.peer(2).unwrap().state, Some(NodeState::Running));
        // Killed at 0.56 s, restarted at 2 s: its numbers start again at 1.
        assert!(matches!(
            l.status(Role::Platform, 1.5),
            PeerStatus::Lost { .. }
        ));
        assert_eq!(
            l.heard(2.0, &beat(2, 1, 0.0, NodeState::Starting)),
            Heard::Rejoined
        );
        assert_eq!(
            l.heard(2.1, &beat(2, 2, 0.0, NodeState::Running)),
            Heard::Fresh
        );
        assert_eq!(l.peer(2).unwrap().rejoins, 1);
        assert!(l.status(Role::Platform, 2.2).is_running());
        // A restart faster than the timeout: told apart by the jump back in numbers.
        for seq in 3..=2000 {
            l.heard(
                2.1 + 1e-4 * seq as f64,
                &beat(2, seq, 0.0, NodeState::Running),
            );
        }
        assert_eq!(
            l.heard(2.4, &beat(2, 1, 0.0, NodeState::Starting)),
            Heard::Rejoined
        );
        assert_eq!(l.peer(2).unwrap().rejoins, 2);
        // A restart faster than the timeout and before 1000 beats: its first heartbeat
        // says `Starting` after `Running` ones.
        for seq in 2..=30 {
            l.heard(
                2.4 + 1e-3 * seq as f64,
                &beat(2, seq, 0.0, NodeState::Running),
            );
        }
        assert_eq!(
            l.heard(2.5, &beat(2, 1, 0.0, NodeState::Starting)),
            Heard::Rejoined
        );
        // A late duplicate of that `Starting` beat cannot be told from another restart
        // (zenoh's reliable links neither duplicate nor reorder); the cost of taking it
        // for one is a reset goal inbox.
        assert_eq!(
            l.heard(2.51, &beat(2, 2, 0.0, NodeState::Running)),
            Heard::Fresh
        );
        assert_eq!(
            l.heard(2.52, &beat(2, 1, 0.0, NodeState::Starting)),
            Heard::Rejoined
        );
        assert_eq!(l.peer(2).unwrap().rejoins, 4);
    }
}
