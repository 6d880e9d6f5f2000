//! One node's side of the wire, shared by the world and the agents: its zenoh session,
//! inbox, the liveness of the others and its own heartbeat ([`Link`]); the log of another
//! node lost and back ([`Watch`]); and the start-up wait ([`wait_for`]).

use std::time::{Duration, Instant};

use crate::config::TrialConfig;
use crate::liveness::{Heard, Liveness, PeerStatus};
use crate::net::{Inbox, NetConfig, Node};
use crate::wire::{Message, NodeState, Payload, Role};

use super::types::{DistributedError, PeerEvent};

/// One node's zenoh session, inbox, liveness and heartbeat.
pub(super) struct Link {
    pub(super) node: Node,
    pub(super) inbox: Inbox,
    pub(super) buf: Vec<Message>,
    pub(super) liveness: Liveness,
    pub(super) start: Instant,
    pub(super) next_beat_secs: f64,
    pub(super) beat_period_secs: f64,
    pub(super) role: Role,
    pub(super) state: NodeState,
}

impl Link {
    pub(super) fn open(
        net: &NetConfig,
        role: Role,
        config: &TrialConfig,
    ) -> Result<Self, DistributedError> {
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

    pub(super) fn wall(&self) -> f64 {
        self.start.elapsed().as_secs_f64()
    }

    /// Waits up to `timeout` for messages; each with what it says about its sender.
    pub(super) fn poll(&mut self, timeout: Duration) -> Vec<(Message, Heard)> {
        self.buf.clear();
        self.inbox.wait(timeout, &mut self.buf);
        let now = self.wall();
        self.buf
            .iter()
            .map(|m| (*m, self.liveness.heard(now, m)))
            .collect()
    }

    /// A heartbeat stamped `t_secs` if one is due.
    pub(super) fn beat(&mut self, t_secs: f64) -> Result<(), DistributedError> {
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

    pub(super) fn set_state(&mut self, state: NodeState) {
        if state != self.state {
            self.state = state;
            self.next_beat_secs = 0.0; // tell the others at once
        }
    }

    pub(super) fn status(&self, role: Role) -> PeerStatus {
        self.liveness.status(role, self.wall())
    }

    pub(super) fn publish(
        &mut self,
        t_secs: f64,
        payload: Payload,
    ) -> Result<(), DistributedError> {
        self.node.publish(t_secs, payload)?;
        Ok(())
    }
}

/// Tracks one other node's participation for the event log.
#[derive(Debug, Clone, Copy)]
pub(super) struct Watch {
    pub(super) role: Role,
    pub(super) up: bool,
}

impl Watch {
    pub(super) fn new(role: Role) -> Self {
        Watch { role, up: true }
    }

    /// Logs a change to lost (silent for longer than the timeout) or back, seen at trial
    /// time `t_secs`.
    pub(super) fn update(&mut self, link: &Link, t_secs: f64, events: &mut Vec<PeerEvent>) -> bool {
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
pub(super) fn wait_for(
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
