//! How old the other agent's goal is, and whether to act on it (MODEL.md §6, step 6).
//!
//! A goal message is stamped by its sender (`stamp_secs`). Its age at use,
//! `a = t_now − t_stamp`, is the sum of two parts that mean different things:
//!
//! - the **delay** `d = t_seen − t_stamp`, its age when this agent first saw it (the link's
//!   latency plus the receiver's polling), which a slow but steady link keeps constant;
//! - the **silence** `s = t_now − t_seen`, how long nothing newer has come, which grows
//!   only when the link or the sender stops.
//!
//! A single limit on `a` (0.5 s) mixes them: at a steady 0.42 s latency the age
//! of the platform's goal runs through 0.42-0.54 s with every 0.1 s message, so the goal
//! would turn stale for 20 ms of every 100 and abort every descent (docs/DECISIONS.md has
//! the measurement). A goal is **fresh** here when `s ≤ s_max` (the silence limit,
//! `multirotor.stale_after_secs`) and `d ≤ d_max` (`multirotor.max_goal_delay_secs`), so a
//! constant latency up to `d_max` is tolerated and an outage is still caught after `s_max`.
//! [`PeerGoal`] keeps the newest goal and when it was first seen.

use crate::channel::GoalMessage;

/// The limits of a fresh goal (see the module's doc).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FreshnessLimits {
    /// The silence limit `s_max`: nothing newer for longer than this is stale, s.
    pub silence_secs: f64,
    /// The delay limit `d_max`: a goal that was older than this when it arrived is stale, s.
    pub max_delay_secs: f64,
}

/// The other agent's goal as this agent saw it arrive.
#[derive(Debug, Clone, Default)]
pub struct PeerGoal {
    newest: Option<GoalMessage>,
    first_seen_secs: f64,
    /// The goal before the newest (for [`PeerGoal::goal_speed_m_s`]).
    previous: Option<GoalMessage>,
    /// The goals seen, stamped within [`GOAL_HISTORY_SECS`] of the newest, oldest first
    /// (for [`PeerGoal::peak_goal_speed_m_s`]).
    history: std::collections::VecDeque<GoalMessage>,
}

/// How far back by stamp [`PeerGoal`] keeps the goals it saw, s.
pub const GOAL_HISTORY_SECS: f64 = 3.0;

impl PeerGoal {
    /// Notes the inbox's newest goal `latest` at `now_secs`: a goal not seen before becomes
    /// the newest, first seen now; no goal (the inbox was reset) forgets it.
    pub fn observe(&mut self, latest: Option<&GoalMessage>, now_secs: f64) {
        match latest {
            None => *self = Self::default(),
            Some(m) if self.newest.as_ref() != Some(m) => {
                self.previous = self.newest.replace(*m);
                self.first_seen_secs = now_secs;
                self.history.push_back(*m);
                while self.history.len() > 1
                    && self.history.front().is_some_and(|o| {
                        // Older than the window, or stamps that do not compare.
                        let oldest = m.stamp_secs - GOAL_HISTORY_SECS;
                        matches!(
                            o.stamp_secs.partial_cmp(&oldest),
                            None | Some(std::cmp::Ordering::Less)
                        )
                    })
                {
                    self.history.pop_front();
                }
            }
            Some(_) => {}
        }
    }

    /// The newest goal seen.
    #[must_use]
    pub fn newest(&self) -> Option<&GoalMessage> {
        self.newest.as_ref()
    }

    /// The newest goal's delay `d = t_seen − t_stamp`, s (0 for a stamp in the future).
    #[must_use]
    pub fn delay_secs(&self) -> Option<f64> {
        self.newest
            .map(|m| (self.first_seen_secs - m.stamp_secs).max(0.0))
    }

    /// The silence `s = t_now − t_seen`, s.
    #[must_use]
    pub fn silence_secs(&self, now_secs: f64) -> Option<f64> {
        self.newest
            .map(|_| (now_secs - self.first_seen_secs).max(0.0))
    }

    /// How fast the other agent's goal moves, from its newest two, m/s:
    /// `|g_n − g_{n−1}| / (t_n − t_{n−1})` in x-y by their stamps (0 before the second goal,
    /// or for stamps that do not increase).
    #[must_use]
    pub fn goal_speed_m_s(&self) -> f64 {
        match (self.newest, self.previous) {
            (Some(n), Some(p)) if n.stamp_secs > p.stamp_secs => {
                let d = (n.goal[0] - p.goal[0]).hypot(n.goal[1] - p.goal[1]);
                let v = d / (n.stamp_secs - p.stamp_secs);
                if v.is_finite() { v } else { 0.0 }
            }
            _ => 0.0,
        }
    }

    /// The other agent's goal's largest speed over the goals stamped within `window_secs`
    /// before the newest, m/s: `max_i |g_i − g_{i−1}| / (t_i − t_{i−1})` over consecutive
    /// goals seen with `t_{i−1} ≥ t_n − window_secs`, and at least
    /// [`PeerGoal::goal_speed_m_s`]. A goal `a` old moved on, unseen, for `a`; how fast it
    /// moved over the `a` before it bounds that better than its last two alone, which a
    /// delayed consensus swinging back and forth shows at rest at each turn.
    #[must_use]
    pub fn peak_goal_speed_m_s(&self, window_secs: f64) -> f64 {
        let Some(n) = self.newest else {
            return 0.0;
        };
        let since = n.stamp_secs - window_secs.max(0.0);
        let peak = self
            .history
            .iter()
            .zip(self.history.iter().skip(1))
            .filter(|(p, c)| p.stamp_secs >= since && c.stamp_secs > p.stamp_secs)
            .map(|(p, c)| {
                (c.goal[0] - p.goal[0]).hypot(c.goal[1] - p.goal[1]) / (c.stamp_secs - p.stamp_secs)
            })
            .filter(|v| v.is_finite())
            .fold(0.0, f64::max);
        peak.max(self.goal_speed_m_s())
    }

    /// The newest goal's age at `now_secs`, `t_now − t_stamp`, s (0 for a stamp in the
    /// future).
    #[must_use]
    pub fn age_secs(&self, now_secs: f64) -> Option<f64> {
        self.newest.map(|m| (now_secs - m.stamp_secs).max(0.0))
    }

    /// The newest goal if it is fresh at `now_secs`: `s ≤ s_max` and `d ≤ d_max`.
    #[must_use]
    pub fn fresh(&self, now_secs: f64, limits: &FreshnessLimits) -> Option<&GoalMessage> {
        let (d, s) = (self.delay_secs()?, self.silence_secs(now_secs)?);
        (s <= limits.silence_secs && d <= limits.max_delay_secs)
            .then_some(())
            .and(self.newest.as_ref())
    }

    /// The newest goal's `[x, y]`, held as it is until the next (`None` before any).
    ///
    /// Not extrapolated: moving each other's goals on by their velocities from the last
    /// two messages on both agents destabilises the delayed consensus (measured at 0.42 s
    /// latency in docs/DECISIONS.md).
    #[must_use]
    pub fn goal_xy(&self) -> Option<[f64; 2]> {
        self.newest.map(|n| [n.goal[0], n.goal[1]])
    }
}

#[cfg(test)]
#[allow(clippy::float_cmp)] // exact values by construction
mod tests {
    use super::*;
    use crate::channel::AgentKind;

    const LIMITS: FreshnessLimits = FreshnessLimits {
        silence_secs: 0.5,
        max_delay_secs: 1.5,
    };

    fn msg(seq: u64, stamp_secs: f64, x: f64) -> GoalMessage {
        GoalMessage {
            sender: AgentKind::Platform,
            seq,
            stamp_secs,
            goal: [x, 0.2, 1.0],
            landing_possible: true,
        }
    }

    #[test]
    fn the_peak_goal_speed_spans_the_window_before_the_newest() {
        // Goals at 10 Hz moving 0.04 m per 0.1 s (0.4 m/s), then stopping at a turn.
        let mut peer = PeerGoal::default();
        let xs = [0.0, 0.04, 0.08, 0.12, 0.16, 0.1605, 0.161];
        for (i, x) in xs.iter().enumerate() {
            peer.observe(
                Some(&msg(i as u64, 0.1 * i as f64, *x)),
                0.1 * i as f64 + 1.0,
            );
        }
        // The last two: 5 mm/s; over the 0.25 s before the newest (stamps 0.35-0.6): the
        // two 0.5 mm steps; over 0.35 s: the 0.4 m/s step from 0.3 to 0.4 too.
        assert!((peer.goal_speed_m_s() - 0.005).abs() < 1e-9);
        assert!((peer.peak_goal_speed_m_s(0.25) - 0.005).abs() < 1e-9);
        assert!((peer.peak_goal_speed_m_s(0.35) - 0.4).abs() < 1e-9);
        assert!((peer.peak_goal_speed_m_s(0.0) - 0.005).abs() < 1e-9);
        assert_eq!(PeerGoal::default().peak_goal_speed_m_s(1.0), 0.0);
    }

    #[test]
    fn a_steady_latency_stays_fresh_and_a_silence_goes_stale() {
        // A 10 Hz sender behind a 0.42 s link, seen at 50 Hz: the age at use runs through
        // 0.42-0.54 s (a single 0.5 s limit would call 20 % of the periods stale),
        // the delay stays 0.42 s and the silence under 0.12 s.
        let mut peer = PeerGoal::default();
        let mut fresh = 0;
        for i in 0..500_u64 {
            let now_ms = 1000 + 20 * i;
            let now = now_ms as f64 * 1e-3;
            let newest_sent = (now_ms - 420) / 100;
            let m = msg(newest_sent, 0.1 * newest_sent as f64, 0.0);
            peer.observe(Some(&m), now);
            // (The first goal was sent before the receiver started looking.)
            if newest_sent > 5 {
                let d = peer.delay_secs().unwrap();
                assert!((0.42 - 1e-9..0.44 + 1e-9).contains(&d), "delay {d}");
            }
            fresh += usize::from(peer.fresh(now, &LIMITS).is_some());
        }
        assert_eq!(fresh, 500);
        // Then nothing for 0.5 s: fresh up to the limit, stale just after it.
        let seen = peer.first_seen_secs;
        assert!(peer.fresh(seen + 0.5, &LIMITS).is_some());
        assert!(peer.fresh(seen + 0.501, &LIMITS).is_none());
        assert_eq!(peer.silence_secs(seen + 0.75), Some(0.75));
    }

    #[test]
    fn a_goal_delayed_beyond_the_limit_is_stale_and_a_reset_forgets() {
        let mut peer = PeerGoal::default();
        assert!(peer.fresh(0.0, &LIMITS).is_none());
        peer.observe(Some(&msg(1, 0.0, 0.0)), 1.6);
        assert_eq!(peer.delay_secs(), Some(1.6));
        assert!(
            peer.fresh(1.6, &LIMITS).is_none(),
            "1.6 s on arrival > 1.5 s"
        );
        // A stamp from the future has no delay, and goes silent like any other.
        peer.observe(Some(&msg(2, 9.0, 0.0)), 2.0);
        assert_eq!(peer.delay_secs(), Some(0.0));
        assert!(peer.fresh(2.4, &LIMITS).is_some());
        assert!(peer.fresh(2.6, &LIMITS).is_none());
        peer.observe(None, 2.7);
        assert!(peer.newest().is_none() && peer.delay_secs().is_none());
    }
}
