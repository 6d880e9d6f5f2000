//! Which sequence numbers a receiver takes from one stream.
//!
//! Every message carries its sender's *session* (a random number drawn once per run of
//! the sending node) and a sequence number, +1 per message of its topic in that session
//! ([`crate::wire::Message`]). A [`SeqWindow`] judges one stream (one sender, one topic):
//!
//! - **In the window:** a number `s` of a known session whose last accepted number is
//!   `l` is taken iff `l < s ≤ l + W`, `W =` [`SEQ_WINDOW`]. At or below `l` is old (a
//!   duplicate, a replay, late); above `l + W` is beyond the window. Neither moves `l`,
//!   so one huge number (`2^63`) cannot lock the receiver out of the numbers that follow.
//! - **A new session is a restart:** its first number is taken iff `s ≤ W` (a restarted
//!   node numbers from 1); the first message ever heard on a stream is taken whatever its
//!   number (the receiver may have started late). The last [`SESSIONS_KEPT`] sessions are
//!   remembered, each with its own `l`, so a message claiming a new session (a forgery)
//!   does not shut out the session that goes on.
//! - **Resynchronisation:** [`RESYNC_RUN`] refused numbers in a row that follow one
//!   another (`s, s + 1, s + 2` of one session) are the sender's real numbers: the last
//!   is taken and `l` moves to it. This recovers from a gap longer than the window (a
//!   long network partition) and from a forged number inside the window (which moved `l`
//!   ahead of the sender): the sender is heard again after at most `RESYNC_RUN − 1` of its
//!   messages are refused.
//!
//! What this does not do: without authentication anyone who can reach the network can
//! read the sessions and numbers and send a message that is taken (a *plausible*
//! forgery); see docs/distributed.md, "What a peer on the network can and cannot do".
//! Sequence numbers only keep order, drop duplicates and replays, and tell a restart from
//! a late message.

/// The largest step `s − l` taken from a known session, and the largest first number of
/// a new session: 64 messages (1.3 s of goals at 50 Hz), well above any gap of a reliable
/// zenoh link, and the most a forged number inside the window can push `l` ahead.
pub const SEQ_WINDOW: u64 = 64;
/// Refused numbers in a row, each one above the last, that resynchronise a stream.
pub const RESYNC_RUN: u32 = 3;
/// Sessions remembered per stream.
pub const SESSIONS_KEPT: usize = 4;

/// How a number was taken.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SeqAccepted {
    /// The first message of the stream.
    FirstContact,
    /// In the window of its session.
    Next,
    /// The first message of a new session (the sender restarted).
    NewSession,
    /// The last of [`RESYNC_RUN`] refused numbers in a row.
    Resynced,
}

/// Why a number was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum SeqRejection {
    /// At or below the last accepted number of its session.
    #[error(
        "sequence number {seq} is not above the last accepted {last} (duplicate, replay or late)"
    )]
    Old {
        /// The number received.
        seq: u64,
        /// The last accepted number of its session.
        last: u64,
    },
    /// More than [`SEQ_WINDOW`] above the last accepted number.
    #[error("sequence number {seq} is more than {SEQ_WINDOW} above the last accepted {last}")]
    BeyondWindow {
        /// The number received.
        seq: u64,
        /// The last accepted number of its session.
        last: u64,
    },
    /// A new session whose first number is not a fresh start.
    #[error(
        "a new session starting at sequence number {seq} (a restart starts at most at {SEQ_WINDOW})"
    )]
    NewSessionTooFar {
        /// The number received.
        seq: u64,
    },
}

#[derive(Debug, Clone, Copy)]
struct Track {
    session: u64,
    last: u64,
    used: u64,
}

#[derive(Debug, Clone, Copy)]
struct Run {
    session: u64,
    seq: u64,
    len: u32,
}

/// The sequence state of one stream (see the module documentation).
#[derive(Debug, Clone, Default)]
pub struct SeqWindow {
    tracks: Vec<Track>,
    run: Option<Run>,
    clock: u64,
}

impl SeqWindow {
    /// A stream not heard yet.
    #[must_use]
    pub fn new() -> Self {
        Self::default()
    }

    /// Judges number `seq` of session `session`, and remembers it if it is taken.
    ///
    /// # Errors
    /// The [`SeqRejection`] of a refused number (the state is unchanged but for the run
    /// of refused numbers that may resynchronise the stream).
    pub fn offer(&mut self, session: u64, seq: u64) -> Result<SeqAccepted, SeqRejection> {
        self.clock += 1;
        match self.judge(session, seq) {
            Ok(verdict) => {
                self.run = None;
                self.take(session, seq);
                Ok(verdict)
            }
            Err(rejection) => {
                let run = match self.run {
                    Some(r) if r.session == session && seq == r.seq.wrapping_add(1) => Run {
                        seq,
                        len: r.len + 1,
                        ..r
                    },
                    _ => Run {
                        session,
                        seq,
                        len: 1,
                    },
                };
                if run.len >= RESYNC_RUN {
                    self.run = None;
                    self.take(session, seq);
                    return Ok(SeqAccepted::Resynced);
                }
                self.run = Some(run);
                Err(rejection)
            }
        }
    }

    /// The last accepted number of `session`, if it is remembered.
    #[must_use]
    pub fn last(&self, session: u64) -> Option<u64> {
        self.tracks
            .iter()
            .find(|t| t.session == session)
            .map(|t| t.last)
    }

    fn judge(&self, session: u64, seq: u64) -> Result<SeqAccepted, SeqRejection> {
        if self.tracks.is_empty() {
            return Ok(SeqAccepted::FirstContact);
        }
        match self.tracks.iter().find(|t| t.session == session) {
            Some(t) if seq <= t.last => Err(SeqRejection::Old { seq, last: t.last }),
            Some(t) if seq - t.last > SEQ_WINDOW => {
                Err(SeqRejection::BeyondWindow { seq, last: t.last })
            }
            Some(_) => Ok(SeqAccepted::Next),
            None if seq <= SEQ_WINDOW => Ok(SeqAccepted::NewSession),
            None => Err(SeqRejection::NewSessionTooFar { seq }),
        }
    }

    fn take(&mut self, session: u64, seq: u64) {
        let used = self.clock;
        if let Some(t) = self.tracks.iter_mut().find(|t| t.session == session) {
            t.last = seq;
            t.used = used;
            return;
        }
        if self.tracks.len() >= SESSIONS_KEPT
            && let Some(oldest) = (0..self.tracks.len()).min_by_key(|&k| self.tracks[k].used)
        {
            self.tracks.swap_remove(oldest);
        }
        self.tracks.push(Track {
            session,
            last: seq,
            used,
        });
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    const S: u64 = 0x5EED_0001;

    #[test]
    fn a_huge_number_is_refused_and_does_not_lock_the_stream() {
        let mut w = SeqWindow::new();
        assert_eq!(w.offer(S, 300), Ok(SeqAccepted::FirstContact));
        assert_eq!(w.offer(S, 301), Ok(SeqAccepted::Next));
        // A forgery: the sender's own session, number 2^63.
        assert_eq!(
            w.offer(S, 1 << 63),
            Err(SeqRejection::BeyondWindow {
                seq: 1 << 63,
                last: 301
            })
        );
        assert_eq!(w.last(S), Some(301));
        for seq in 302..400 {
            assert_eq!(w.offer(S, seq), Ok(SeqAccepted::Next), "{seq}");
        }
        // Duplicates and replays are old; a gap inside the window is taken.
        assert_eq!(
            w.offer(S, 399),
            Err(SeqRejection::Old {
                seq: 399,
                last: 399
            })
        );
        assert_eq!(
            w.offer(S, 10),
            Err(SeqRejection::Old { seq: 10, last: 399 })
        );
        assert_eq!(w.offer(S, 399 + SEQ_WINDOW), Ok(SeqAccepted::Next));
    }

    #[test]
    fn a_restart_is_a_new_session_and_a_forged_one_does_not_shut_out_the_real_one() {
        let mut w = SeqWindow::new();
        for seq in 1..=500 {
            w.offer(S, seq).unwrap();
        }
        // Restarted: a new session numbering from 1.
        assert_eq!(w.offer(S + 1, 1), Ok(SeqAccepted::NewSession));
        assert_eq!(w.offer(S + 1, 2), Ok(SeqAccepted::Next));
        // A new session cannot start at a huge number...
        assert_eq!(
            w.offer(S + 2, 1 << 63),
            Err(SeqRejection::NewSessionTooFar { seq: 1 << 63 })
        );
        // ...and one that starts plausibly (a forgery) leaves the others their numbers.
        assert_eq!(w.offer(S + 3, 1), Ok(SeqAccepted::NewSession));
        assert_eq!(w.offer(S + 1, 3), Ok(SeqAccepted::Next));
        assert_eq!(w.offer(S, 501), Ok(SeqAccepted::Next));
    }

    #[test]
    fn a_run_of_three_resynchronises_after_a_long_gap_or_a_forged_jump() {
        let mut w = SeqWindow::new();
        w.offer(S, 1).unwrap();
        // A partition: 1000 messages lost, then the sender's numbers go on.
        assert!(w.offer(S, 1001).is_err());
        assert!(w.offer(S, 1002).is_err());
        assert_eq!(w.offer(S, 1003), Ok(SeqAccepted::Resynced));
        assert_eq!(w.offer(S, 1004), Ok(SeqAccepted::Next));
        // A forged number inside the window pushes `l` ahead of the sender: two of the
        // sender's messages are refused, the third resynchronises.
        assert_eq!(w.offer(S, 1004 + SEQ_WINDOW), Ok(SeqAccepted::Next));
        assert!(w.offer(S, 1005).is_err());
        assert!(w.offer(S, 1006).is_err());
        assert_eq!(w.offer(S, 1007), Ok(SeqAccepted::Resynced));
        assert_eq!(w.offer(S, 1008), Ok(SeqAccepted::Next));
        // The same number again and again never resynchronises.
        for _ in 0..10 {
            assert!(w.offer(S, 5).is_err());
        }
        assert_eq!(w.last(S), Some(1008));
    }

    proptest::proptest! {
        /// Whatever single forged messages are slipped between a sender's messages (any
        /// session, any number), each costs the sender at most `RESYNC_RUN − 1` refused
        /// messages: the stream is never locked.
        #[test]
        fn single_forgeries_cost_at_most_two_genuine_messages(
            forged in proptest::collection::vec(
                (0usize..300, proptest::bool::ANY, proptest::num::u64::ANY), 0..20)
        ) {
            let mut w = SeqWindow::new();
            let mut refused = 0u64;
            for seq in 1..=300u64 {
                for &(_, same_session, number) in forged.iter().filter(|f| f.0 == seq as usize) {
                    let session = if same_session { S } else { number.rotate_left(7) };
                    let _ = w.offer(session, number);
                }
                if w.offer(S, seq).is_err() {
                    refused += 1;
                }
            }
            let distinct = {
                let mut at: Vec<usize> = forged.iter().map(|f| f.0).collect();
                at.sort_unstable();
                at.dedup();
                at.len() as u64
            };
            // Several forgeries at one place count once per message slipped in.
            proptest::prop_assert!(
                refused <= u64::from(RESYNC_RUN - 1) * forged.len() as u64,
                "{refused} refused for {} forgeries at {distinct} places", forged.len()
            );
        }
    }
}
