//! Who sent a DDS sample, as a subscription checks it: the one writer it takes samples
//! from ([`WriterLock`]) and the writers its reader was offered but did not match
//! ([`Discovery`], from the participant's status events).

use std::sync::{Arc, Mutex, PoisonError};

use ros2_client::dds::rustdds::qos::QosPolicyId;
use ros2_client::dds::rustdds::{
    DomainParticipantStatusEvent, DomainParticipantStatusListener, GUID, QosPolicies,
    StatusEvented, policy,
};

/// A DDS GUID as its 16 bytes: the participant's 12-byte prefix, then the 4-byte entity
/// id (what ROS 2 Jazzy calls an endpoint's GID).
pub type Guid = [u8; 16];

/// The 16 bytes of a RustDDS GUID.
#[must_use]
pub fn guid_bytes(guid: GUID) -> Guid {
    ros2_client::Gid::from(guid).to_bytes16()
}

/// A GUID as DDS tools print it: the prefix in three groups of 8 hex digits, a `.` and
/// the entity id (`010f3a6c.0c8f0100.01000000.00001103`).
#[must_use]
pub fn guid_string(guid: &Guid) -> String {
    let hex = |b: &[u8]| b.iter().map(|x| format!("{x:02x}")).collect::<String>();
    format!(
        "{}.{}.{}.{}",
        hex(&guid[0..4]),
        hex(&guid[4..8]),
        hex(&guid[8..12]),
        hex(&guid[12..16])
    )
}

/// Why a [`WriterLock`] refused a sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WriterRefusal {
    /// From another writer than the one the lock holds.
    OtherWriter,
    /// From the locked writer, with a sequence number not above the last one taken (a
    /// repeat, or out of order: an older pose must not replace a newer one).
    Replayed,
}

/// Which writer's samples a subscription takes: none is locked until a valid sample is
/// taken ([`accept`](Self::accept)); its writer is then the topic's source, and a sample
/// is admitted only if it comes from that writer with a sequence number above the last
/// one taken. Motion capture publishes one topic per rigid body, so a second writer on it
/// is a misconfigured lab or a forger; either way its poses must not be mixed in.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct WriterLock {
    source: Option<(Guid, i64)>,
}

impl WriterLock {
    /// Whether a sample of `writer` numbered `sequence_number` may be taken (the lock is
    /// not changed: the sample must be valid too, then [`accept`](Self::accept)ed).
    ///
    /// # Errors
    /// The [`WriterRefusal`].
    pub fn check(&self, writer: &Guid, sequence_number: i64) -> Result<(), WriterRefusal> {
        match &self.source {
            None => Ok(()),
            Some((locked, _)) if locked != writer => Err(WriterRefusal::OtherWriter),
            Some((_, last)) if sequence_number <= *last => Err(WriterRefusal::Replayed),
            Some(_) => Ok(()),
        }
    }

    /// Records a taken sample: its writer becomes the source if there is none, its
    /// sequence number the last one taken. A sample [`check`](Self::check) refuses
    /// changes nothing.
    pub fn accept(&mut self, writer: Guid, sequence_number: i64) {
        if self.check(&writer, sequence_number).is_ok() {
            self.source = Some((writer, sequence_number));
        }
    }

    /// The writer locked onto.
    #[must_use]
    pub fn source(&self) -> Option<Guid> {
        self.source.map(|(g, _)| g)
    }

    /// The sequence number of the last sample taken.
    #[must_use]
    pub fn last_sequence(&self) -> Option<i64> {
        self.source.map(|(_, n)| n)
    }
}

/// A writer a local reader was offered and did not match, and the first QoS policy on
/// which they differ (DDS matches them only if the writer offers at least what the
/// reader requests).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Incompatible {
    /// The local reader.
    pub reader: Guid,
    /// The remote writer.
    pub writer: Guid,
    /// The policy, as DDS names it (`RELIABILITY`, `DURABILITY`, `OWNERSHIP`, ...).
    pub policy: &'static str,
    /// What the reader requests of it (`best effort`, `volatile`, ...; empty for the
    /// policies not spelled out).
    pub requested: String,
    /// What the writer offers.
    pub offered: String,
}

/// The most events read per [`Discovery::incompatible_for`] call (the participant's
/// channel holds 2048; the rest wait for the next call).
pub const MAX_EVENTS_PER_POLL: usize = 1024;
/// The most incompatible writers remembered per participant (a flood of them cannot grow
/// memory; the first ones are kept).
pub const MAX_INCOMPATIBLE: usize = 64;

struct Inner {
    listener: DomainParticipantStatusListener,
    incompatible: Vec<Incompatible>,
}

/// A participant's status events, read on demand and kept for its subscriptions: each
/// participant has one channel of them, so the node and its subscriptions share this.
#[derive(Clone)]
pub struct Discovery(Arc<Mutex<Inner>>);

impl std::fmt::Debug for Discovery {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let n = self
            .0
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .incompatible
            .len();
        f.debug_struct("Discovery")
            .field("incompatible", &n)
            .finish_non_exhaustive()
    }
}

impl Discovery {
    /// Reads the status events of the participant `listener` belongs to.
    #[must_use]
    pub fn new(listener: DomainParticipantStatusListener) -> Self {
        Discovery(Arc::new(Mutex::new(Inner {
            listener,
            incompatible: Vec::new(),
        })))
    }

    /// The writers `reader` did not match that are not in `seen` yet (which they are
    /// added to), after reading the events that have arrived.
    pub fn incompatible_for(&self, reader: &Guid, seen: &mut Vec<Guid>) -> Vec<Incompatible> {
        let mut inner = self.0.lock().unwrap_or_else(PoisonError::into_inner);
        for _ in 0..MAX_EVENTS_PER_POLL {
            let Some(event) = inner.listener.try_recv_status() else {
                break;
            };
            if let DomainParticipantStatusEvent::RemoteWriterQosIncompatible {
                local_reader,
                remote_writer,
                requested_qos,
                offered_qos,
            } = event
            {
                let found = incompatibility(
                    guid_bytes(local_reader),
                    guid_bytes(remote_writer),
                    &requested_qos,
                    &offered_qos,
                );
                let known = inner
                    .incompatible
                    .iter()
                    .any(|i| i.reader == found.reader && i.writer == found.writer);
                if !known && inner.incompatible.len() < MAX_INCOMPATIBLE {
                    inner.incompatible.push(found);
                }
            }
        }
        let mut out = Vec::new();
        for i in &inner.incompatible {
            if i.reader == *reader && !seen.contains(&i.writer) {
                seen.push(i.writer);
                out.push(i.clone());
            }
        }
        out
    }
}

fn reliability(r: Option<policy::Reliability>) -> String {
    match r {
        Some(policy::Reliability::Reliable { .. }) => "reliable".into(),
        // DDS's default for a writer is reliable, for a reader best effort; RustDDS
        // fills both in from discovery, so an absent one is the reader's default.
        Some(policy::Reliability::BestEffort) | None => "best effort".into(),
    }
}

fn durability(d: Option<policy::Durability>) -> String {
    match d {
        Some(policy::Durability::Volatile) | None => "volatile",
        Some(policy::Durability::TransientLocal) => "transient local",
        Some(policy::Durability::Transient) => "transient",
        Some(policy::Durability::Persistent) => "persistent",
    }
    .into()
}

/// Why `offered` does not satisfy `requested`: RustDDS's own compatibility check, the
/// policy named as the DDS specification names it.
fn incompatibility(
    reader: Guid,
    writer: Guid,
    requested: &QosPolicies,
    offered: &QosPolicies,
) -> Incompatible {
    let id = offered.compliance_failure_wrt(requested);
    let (policy, requested_s, offered_s) = match id {
        Some(QosPolicyId::Reliability) => (
            "RELIABILITY",
            reliability(requested.reliability()),
            reliability(offered.reliability()),
        ),
        Some(QosPolicyId::Durability) => (
            "DURABILITY",
            durability(requested.durability()),
            durability(offered.durability()),
        ),
        Some(QosPolicyId::Deadline) => ("DEADLINE", String::new(), String::new()),
        Some(QosPolicyId::LatencyBudget) => ("LATENCY_BUDGET", String::new(), String::new()),
        Some(QosPolicyId::Ownership) => ("OWNERSHIP", String::new(), String::new()),
        Some(QosPolicyId::Liveliness) => ("LIVELINESS", String::new(), String::new()),
        Some(QosPolicyId::Presentation) => ("PRESENTATION", String::new(), String::new()),
        Some(QosPolicyId::DestinationOrder) => ("DESTINATION_ORDER", String::new(), String::new()),
        Some(_) | None => ("(unnamed)", String::new(), String::new()),
    };
    Incompatible {
        reader,
        writer,
        policy,
        requested: requested_s,
        offered: offered_s,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_lock_takes_the_first_valid_writer_in_order() {
        let (a, b) = ([1u8; 16], [2u8; 16]);
        let mut lock = WriterLock::default();
        assert_eq!(lock.check(&b, 9), Ok(()), "nothing locked yet");
        assert_eq!(lock.source(), None, "checking does not lock");
        lock.accept(a, 5);
        assert_eq!((lock.source(), lock.last_sequence()), (Some(a), Some(5)));
        assert_eq!(lock.check(&a, 6), Ok(()));
        assert_eq!(lock.check(&a, 5), Err(WriterRefusal::Replayed));
        assert_eq!(lock.check(&a, 1), Err(WriterRefusal::Replayed));
        assert_eq!(lock.check(&b, 100), Err(WriterRefusal::OtherWriter));
        lock.accept(b, 100);
        assert_eq!(lock.source(), Some(a), "a refused sample changes nothing");
        lock.accept(a, 7);
        assert_eq!(lock.check(&a, 7), Err(WriterRefusal::Replayed));
        assert_eq!(lock.check(&a, 8), Ok(()));
    }

    #[test]
    fn guids_print_as_dds_tools_print_them() {
        let mut g = [0u8; 16];
        g[0] = 0x01;
        g[1] = 0x0f;
        g[15] = 0x03;
        g[14] = 0x11;
        assert_eq!(guid_string(&g), "010f0000.00000000.00000000.00001103");
    }

    #[test]
    fn incompatibilities_name_the_policy_and_both_sides() {
        use ros2_client::dds::rustdds::{Duration, QosPolicyBuilder};
        let reliable = QosPolicyBuilder::new()
            .reliability(policy::Reliability::Reliable {
                max_blocking_time: Duration::ZERO,
            })
            .build();
        let best_effort = QosPolicyBuilder::new()
            .reliability(policy::Reliability::BestEffort)
            .build();
        let i = incompatibility([1; 16], [2; 16], &reliable, &best_effort);
        assert_eq!(
            (i.policy, i.requested.as_str(), i.offered.as_str()),
            ("RELIABILITY", "reliable", "best effort")
        );
        let latched = QosPolicyBuilder::new()
            .durability(policy::Durability::TransientLocal)
            .build();
        let i = incompatibility([1; 16], [2; 16], &latched, &best_effort);
        assert_eq!(
            (i.policy, i.requested.as_str(), i.offered.as_str()),
            ("DURABILITY", "transient local", "volatile")
        );
    }
}
