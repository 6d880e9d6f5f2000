//! The only thing the agents share: goal messages (MODEL.md §5), through a channel.
//!
//! A [`GoalMessage`] carries the sender's goal, its sequence number and its timestamp,
//! and the platform's "landing possible" flag. A [`Channel`] delivers messages one way;
//! the simulator's [`SimChannel`] models latency, jitter, drops and outage windows from a
//! seed. A receiver keeps the newest acceptable message in a [`GoalInbox`], which ignores
//! stale, duplicated and out-of-order messages and rejects goals outside the arena.

use std::collections::VecDeque;

use rand::rngs::ChaCha8Rng;
use rand::{RngExt, SeedableRng};
use serde::{Deserialize, Serialize};

/// The goal-message link between the agents (the `[channel]` table of a trial
/// configuration).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ChannelConfig {
    /// Mean one-way latency, s.
    pub latency_secs: f64,
    /// Latency jitter (standard deviation, truncated at zero latency), s.
    pub jitter_secs: f64,
    /// Probability that a message is lost.
    pub drop_probability: f64,
    /// Windows `[start, end)` (trial time, s) in which every message is lost.
    pub outages: Vec<[f64; 2]>,
}

impl Default for ChannelConfig {
    fn default() -> Self {
        Self {
            latency_secs: 0.005,
            jitter_secs: 0.001,
            drop_probability: 0.0,
            outages: Vec::new(),
        }
    }
}

/// Which agent sent a message.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum AgentKind {
    /// The multirotor.
    Multirotor,
    /// The platform.
    Platform,
}

/// A goal message.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GoalMessage {
    /// Sender.
    pub sender: AgentKind,
    /// Sequence number, increasing by one per message sent.
    pub seq: u64,
    /// Sender's clock when the goal was computed, s.
    pub stamp_secs: f64,
    /// The goal: `g^m` (multirotor) or `[g^s_x, g^s_y, z_d]` (platform), m.
    pub goal: [f64; 3],
    /// Platform only: "landing possible" (MODEL.md §6).
    pub landing_possible: bool,
}

/// One direction of the link between the agents.
pub trait Channel {
    /// Hands `msg` to the link at time `now_secs`.
    fn send(&mut self, now_secs: f64, msg: GoalMessage);
    /// Moves every message that has arrived by `now_secs` into `out`, in arrival order.
    fn receive(&mut self, now_secs: f64, out: &mut Vec<GoalMessage>);
    /// Counters of the link.
    fn stats(&self) -> ChannelStats;
}

/// Counters of one link.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct ChannelStats {
    /// Messages handed to the link.
    pub sent: u64,
    /// Messages lost (random drops and outages).
    pub dropped: u64,
    /// Messages delivered.
    pub delivered: u64,
}

/// The simulator's link: each message independently dropped with probability `p`, or
/// lost inside an outage window, else delivered after `max(0, L + J ε)`, `ε ~ N(0, 1)`
/// (so jitter can reorder messages, which the inbox then sorts out).
#[derive(Debug)]
pub struct SimChannel {
    config: ChannelConfig,
    rng: ChaCha8Rng,
    in_flight: VecDeque<(f64, GoalMessage)>,
    stats: ChannelStats,
}

impl SimChannel {
    /// A link with `config`'s statistics and its own seed.
    #[must_use]
    pub fn new(config: ChannelConfig, seed: u64) -> Self {
        Self {
            config,
            rng: ChaCha8Rng::seed_from_u64(seed),
            in_flight: VecDeque::new(),
            stats: ChannelStats::default(),
        }
    }
}

/// A standard normal draw (Box-Muller).
pub(crate) fn standard_normal(rng: &mut ChaCha8Rng) -> f64 {
    let u1: f64 = rng.random::<f64>().max(f64::MIN_POSITIVE);
    let u2: f64 = rng.random::<f64>();
    (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
}

impl Channel for SimChannel {
    fn send(&mut self, now_secs: f64, msg: GoalMessage) {
        self.stats.sent += 1;
        let in_outage = self
            .config
            .outages
            .iter()
            .any(|w| now_secs >= w[0] && now_secs < w[1]);
        // Always draw both numbers, so the stream does not depend on the outcome.
        let drop_draw: f64 = self.rng.random::<f64>();
        let jitter = self.config.jitter_secs * standard_normal(&mut self.rng);
        if in_outage || drop_draw < self.config.drop_probability {
            self.stats.dropped += 1;
            return;
        }
        let arrival = now_secs + (self.config.latency_secs + jitter).max(0.0);
        // Keep the queue sorted by arrival time.
        let at = self.in_flight.partition_point(|(t, _)| *t <= arrival);
        self.in_flight.insert(at, (arrival, msg));
    }

    fn receive(&mut self, now_secs: f64, out: &mut Vec<GoalMessage>) {
        while let Some(&(t, msg)) = self.in_flight.front() {
            if t > now_secs {
                break;
            }
            self.in_flight.pop_front();
            self.stats.delivered += 1;
            out.push(msg);
        }
    }

    fn stats(&self) -> ChannelStats {
        self.stats
    }
}

/// Why a received message was not taken.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Rejection {
    /// Its sequence number is not newer than the last accepted one (duplicate, stale or
    /// out of order).
    OutOfOrder,
    /// Its goal is not finite or lies outside the arena (or below the deck).
    OutsideArena,
    /// It claims to come from the receiver itself.
    WrongSender,
}

/// The newest acceptable goal from the other agent.
#[derive(Debug, Clone)]
pub struct GoalInbox {
    expected_sender: AgentKind,
    arena_half_width: f64,
    min_altitude_m: f64,
    latest: Option<GoalMessage>,
    /// Messages rejected as out of order.
    pub rejected_out_of_order: u64,
    /// Messages rejected as outside the arena.
    pub rejected_outside: u64,
}

impl GoalInbox {
    /// An inbox for messages from `expected_sender`, whose goals must lie in
    /// `|x|, |y| ≤ arena_half_width` and (multirotor goals) at or above `min_altitude_m`.
    #[must_use]
    pub fn new(expected_sender: AgentKind, arena_half_width: f64, min_altitude_m: f64) -> Self {
        Self {
            expected_sender,
            arena_half_width,
            min_altitude_m,
            latest: None,
            rejected_out_of_order: 0,
            rejected_outside: 0,
        }
    }

    /// Lowers (or raises) the floor of the multirotor's goals, m: at sea the deck heaves
    /// below its nominal height, and the multirotor's goal follows it down.
    pub fn set_min_altitude_m(&mut self, min_altitude_m: f64) {
        self.min_altitude_m = min_altitude_m;
    }

    /// Offers a message.
    ///
    /// # Errors
    /// The [`Rejection`] if the message is not taken.
    pub fn offer(&mut self, msg: &GoalMessage) -> Result<(), Rejection> {
        if msg.sender != self.expected_sender {
            return Err(Rejection::WrongSender);
        }
        if let Some(last) = &self.latest
            && msg.seq <= last.seq
        {
            self.rejected_out_of_order += 1;
            return Err(Rejection::OutOfOrder);
        }
        let a = self.arena_half_width + 1e-9;
        let g = msg.goal;
        let inside = g.iter().all(|v| v.is_finite())
            && msg.stamp_secs.is_finite()
            && g[0].abs() <= a
            && g[1].abs() <= a
            && (self.expected_sender == AgentKind::Platform || g[2] >= self.min_altitude_m - 1e-9);
        if !inside {
            self.rejected_outside += 1;
            return Err(Rejection::OutsideArena);
        }
        self.latest = Some(*msg);
        Ok(())
    }

    /// Forgets the newest message, so that the next one is taken whatever its sequence
    /// number: for a sender that restarted (its numbers start again at 1; see
    /// [`crate::liveness`]).
    pub fn reset(&mut self) {
        self.latest = None;
    }

    /// The newest accepted message.
    #[must_use]
    pub fn latest(&self) -> Option<&GoalMessage> {
        self.latest.as_ref()
    }

    /// The newest accepted message if it is at most `max_age_secs` old at `now_secs`.
    #[must_use]
    pub fn fresh(&self, now_secs: f64, max_age_secs: f64) -> Option<&GoalMessage> {
        self.latest
            .as_ref()
            .filter(|m| now_secs - m.stamp_secs <= max_age_secs)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn msg(seq: u64, t: f64) -> GoalMessage {
        GoalMessage {
            sender: AgentKind::Platform,
            seq,
            stamp_secs: t,
            goal: [0.1, 0.2, 1.0],
            landing_possible: false,
        }
    }

    #[test]
    fn latency_and_drop_statistics_match_the_configuration() {
        let config = ChannelConfig {
            latency_secs: 0.05,
            jitter_secs: 0.01,
            drop_probability: 0.2,
            outages: vec![],
        };
        let mut ch = SimChannel::new(config, 11);
        let n = 20_000;
        let mut delays = Vec::new();
        let mut out = Vec::new();
        for i in 0..n {
            let t = i as f64 * 1e-3;
            ch.send(t, msg(i, t));
            ch.receive(t, &mut out);
            for m in out.drain(..) {
                delays.push(t - m.stamp_secs);
            }
        }
        ch.receive(1e9, &mut out);
        let s = ch.stats();
        assert_eq!(s.sent, n);
        assert_eq!(s.delivered + s.dropped, n);
        let p = s.dropped as f64 / n as f64;
        // Binomial standard error √(0.2·0.8/20000) = 0.0028: 4σ.
        assert!((p - 0.2).abs() < 0.012, "{p}");
        // Delays observed at 1 ms polling: mean L + ~0.5 ms, sd ≈ J.
        let m = delays.iter().sum::<f64>() / delays.len() as f64;
        let sd = (delays.iter().map(|d| (d - m).powi(2)).sum::<f64>() / delays.len() as f64).sqrt();
        assert!((m - 0.0505).abs() < 1e-3, "mean delay {m}");
        assert!((sd - 0.01).abs() < 1e-3, "delay sd {sd}");
    }

    #[test]
    fn outages_lose_everything_and_the_stream_is_seeded() {
        let config = ChannelConfig {
            latency_secs: 0.0,
            jitter_secs: 0.0,
            drop_probability: 0.0,
            outages: vec![[1.0, 2.0]],
        };
        let mut ch = SimChannel::new(config.clone(), 1);
        let mut out = Vec::new();
        for i in 0..300 {
            let t = i as f64 * 0.01;
            ch.send(t, msg(i, t));
            ch.receive(t, &mut out);
        }
        assert_eq!(ch.stats().dropped, 100);
        assert!(
            out.iter()
                .all(|m| m.stamp_secs < 1.0 || m.stamp_secs >= 2.0 - 1e-9)
        );
        let run = |seed| {
            let mut ch = SimChannel::new(
                ChannelConfig {
                    drop_probability: 0.5,
                    jitter_secs: 0.01,
                    ..config.clone()
                },
                seed,
            );
            let mut out = Vec::new();
            for i in 0..100 {
                ch.send(i as f64 * 0.01, msg(i, 0.0));
            }
            ch.receive(10.0, &mut out);
            out.iter().map(|m| m.seq).collect::<Vec<_>>()
        };
        assert_eq!(run(5), run(5));
        assert_ne!(run(5), run(6));
    }

    #[test]
    fn inbox_ignores_stale_and_out_of_order_and_rejects_outside_goals() {
        let mut inbox = GoalInbox::new(AgentKind::Platform, 1.5, 1.0);
        assert!(inbox.offer(&msg(3, 0.3)).is_ok());
        assert_eq!(inbox.offer(&msg(2, 0.2)), Err(Rejection::OutOfOrder));
        assert_eq!(inbox.offer(&msg(3, 0.3)), Err(Rejection::OutOfOrder));
        let mut far = msg(4, 0.4);
        far.goal[0] = 1.6;
        assert_eq!(inbox.offer(&far), Err(Rejection::OutsideArena));
        let mut nan = msg(5, 0.5);
        nan.goal[1] = f64::NAN;
        assert_eq!(inbox.offer(&nan), Err(Rejection::OutsideArena));
        let mut wrong = msg(6, 0.6);
        wrong.sender = AgentKind::Multirotor;
        assert_eq!(inbox.offer(&wrong), Err(Rejection::WrongSender));
        assert_eq!(inbox.latest().unwrap().seq, 3);
        assert!(inbox.fresh(0.8, 0.5).is_some());
        assert!(inbox.fresh(0.81, 0.5).is_none(), "0.51 s old is stale");
        assert_eq!(
            (inbox.rejected_out_of_order, inbox.rejected_outside),
            (2, 2)
        );
        // A multirotor goal below the deck is outside.
        let mut m_inbox = GoalInbox::new(AgentKind::Multirotor, 1.5, 1.0);
        let mut low = msg(1, 0.0);
        low.sender = AgentKind::Multirotor;
        low.goal[2] = 0.9;
        assert_eq!(m_inbox.offer(&low), Err(Rejection::OutsideArena));
        // A restarted sender numbers from 1 again: refused until the inbox is reset.
        assert_eq!(inbox.offer(&msg(1, 2.0)), Err(Rejection::OutOfOrder));
        inbox.reset();
        assert!(inbox.latest().is_none());
        assert!(inbox.offer(&msg(1, 2.0)).is_ok());
    }
}
