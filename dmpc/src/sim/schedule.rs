//! The simulator's fixed-step schedule: the `k`-th run of an activity of rate `r` from
//! step `i_0` is due at `t_k = i_0 dt + k / r` and runs on step `i_k = i_0 + ⌈k / (r dt)⌉`
//! (each MPC, the 240 Hz pose feedback, the observer's samples, the online GP's tilt
//! samples and reconditioning).

use super::observer::SAMPLE_RATE_HZ;
use crate::channel::AgentKind;
use crate::config::TrialConfig;

/// A periodic activity of rate `r` on the simulator's fixed step `dt`, from step `i_0`:
/// its `k`-th run (k = 0, 1, ...) is due at `t_k = i_0 dt + k / r` and runs on the first
/// step at or after it, `i_k = i_0 + ⌈k / (r dt)⌉`. Scheduled by accumulated time, so the
/// long-run rate is exactly `r` whether or not `1/r` is a whole number of steps (240 Hz on
/// a 1 ms step runs 4 or 5 steps apart, 240 times a second; a period rounded to 4 steps
/// gave 250 Hz). A rate above `1/dt` runs every step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Periodic {
    offset: u64,
    /// Runs per step, `r dt` (at most 1).
    per_step: f64,
    rate_hz: f64,
    dt_secs: f64,
}

/// Slack on `j r dt` against rounding (`25 · 0.24` is `6 − 1e-15`): far below the smallest
/// fractional part of a run count that is not whole.
const RUN_COUNT_SLACK: f64 = 1e-9;

impl Periodic {
    /// Rate `rate_hz` on the step `dt_secs`, first run on step `offset`.
    #[must_use]
    pub fn new(rate_hz: f64, dt_secs: f64, offset: u64) -> Self {
        Self {
            offset,
            per_step: (rate_hz * dt_secs).min(1.0),
            rate_hz: rate_hz.min(1.0 / dt_secs),
            dt_secs,
        }
    }

    /// Runs on the steps `i_0..=i_0 + j`: `⌊j r dt⌋ + 1`.
    fn runs_through(&self, j: u64) -> u64 {
        (j as f64 * self.per_step + RUN_COUNT_SLACK).floor() as u64 + 1
    }

    /// The step of the `k`-th run, `i_0 + ⌈k / (r dt)⌉` (the first `j` with
    /// `runs_through(j) > k`, so it agrees with [`Self::is_due`] bit for bit).
    #[must_use]
    pub fn step_of(&self, k: u64) -> u64 {
        let mut j = ((k as f64 - RUN_COUNT_SLACK) / self.per_step)
            .ceil()
            .max(0.0) as u64;
        while j > 0 && self.runs_through(j - 1) > k {
            j -= 1;
        }
        while self.runs_through(j) <= k {
            j += 1;
        }
        self.offset + j
    }

    /// The period `1 / r`, s.
    #[must_use]
    pub fn period_secs(&self) -> f64 {
        1.0 / self.rate_hz
    }

    /// The due time of the `k`-th run, `t_k = i_0 dt + k / r`, s.
    #[must_use]
    pub fn time_of(&self, k: u64) -> f64 {
        self.offset as f64 * self.dt_secs + k as f64 / self.rate_hz
    }

    /// Whether the activity runs on step `i`.
    #[must_use]
    pub fn is_due(&self, i: u64) -> bool {
        i == self.offset
            || (i > self.offset
                && self.runs_through(i - self.offset) > self.runs_through(i - self.offset - 1))
    }

    /// The last step at or before `i` on which it ran (`None` before its first).
    #[must_use]
    pub fn last_due(&self, i: u64) -> Option<u64> {
        (i >= self.offset).then(|| self.step_of(self.runs_through(i - self.offset) - 1))
    }

    /// The first step at or after `i` on which it runs.
    #[must_use]
    pub fn next_due(&self, i: u64) -> u64 {
        if i <= self.offset {
            self.offset
        } else {
            self.step_of(self.runs_through(i - self.offset - 1))
        }
    }
}

/// Which step of the simulator's fixed step `dt` each periodic activity runs on: step
/// `i` is at trial time `i dt`; each activity is a [`Periodic`] (an MPC of rate `r` with
/// start offset `t_0` from step `round(t_0/dt)`, the others from step 0).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Schedule {
    /// The simulator's step, s.
    pub dt_secs: f64,
    /// Steps until the time limit.
    pub steps: u64,
    multirotor: Periodic,
    platform: Periodic,
    sense: Periodic,
    sample: Periodic,
    tilt_sample: Periodic,
    recondition: Periodic,
}

impl Schedule {
    /// The schedule of `config`.
    #[must_use]
    pub fn of(config: &TrialConfig) -> Self {
        let dt = config.sim_dt_secs;
        let (mc, pc) = (&config.multirotor, &config.platform);
        let from_zero = |rate_hz: f64| Periodic::new(rate_hz, dt, 0);
        let offset = |secs: f64| (secs / dt).round() as u64;
        Self {
            dt_secs: dt,
            steps: (config.time_limit_secs / dt).ceil() as u64,
            multirotor: Periodic::new(mc.mpc.rate_hz, dt, offset(mc.mpc.start_offset_secs)),
            platform: Periodic::new(pc.mpc.rate_hz, dt, offset(pc.mpc.start_offset_secs)),
            sense: from_zero(config.sensing.rate_hz),
            sample: from_zero(SAMPLE_RATE_HZ),
            tilt_sample: from_zero(1.0 / config.gp.sample_period_secs),
            recondition: from_zero(1.0 / config.gp.recondition_period_secs),
        }
    }

    /// Trial time of step `i`, s.
    #[must_use]
    pub fn time_secs(&self, i: u64) -> f64 {
        i as f64 * self.dt_secs
    }

    fn of_agent(&self, agent: AgentKind) -> &Periodic {
        match agent {
            AgentKind::Multirotor => &self.multirotor,
            AgentKind::Platform => &self.platform,
        }
    }

    /// Whether `agent`'s MPC runs on step `i`.
    #[must_use]
    pub fn is_due(&self, agent: AgentKind, i: u64) -> bool {
        self.of_agent(agent).is_due(i)
    }

    /// The last step at or before `i` on which `agent`'s MPC ran (`None` before its first).
    #[must_use]
    pub fn last_due(&self, agent: AgentKind, i: u64) -> Option<u64> {
        self.of_agent(agent).last_due(i)
    }

    /// The first step at or after `i` on which `agent`'s MPC runs.
    #[must_use]
    pub fn next_due(&self, agent: AgentKind, i: u64) -> u64 {
        self.of_agent(agent).next_due(i)
    }

    /// `agent`'s MPC period, s.
    #[must_use]
    pub fn period_secs(&self, agent: AgentKind) -> f64 {
        self.of_agent(agent).period_secs()
    }

    /// The pose feedback's schedule (MODEL.md §8: 240 Hz).
    #[must_use]
    pub fn sensing(&self) -> &Periodic {
        &self.sense
    }

    /// Whether the poses are measured on step `i`.
    #[must_use]
    pub fn senses(&self, i: u64) -> bool {
        self.sense.is_due(i)
    }

    /// The last step at or before `i` on which the poses were measured.
    #[must_use]
    pub fn last_sense(&self, i: u64) -> u64 {
        self.sense.last_due(i).unwrap_or(0)
    }

    /// Whether the observer gets a [`Sample`](super::Sample) on step `i`.
    #[must_use]
    pub fn samples(&self, i: u64) -> bool {
        self.sample.is_due(i)
    }

    /// Whether the platform measures its own tilt on step `i` (online learning).
    #[must_use]
    pub fn samples_tilt(&self, i: u64) -> bool {
        self.tilt_sample.is_due(i)
    }

    /// The last step at or before `i` on which the platform measured its tilt.
    #[must_use]
    pub fn last_tilt_sample(&self, i: u64) -> u64 {
        self.tilt_sample.last_due(i).unwrap_or(0)
    }

    /// Whether the online GP is reconditioned on step `i`.
    #[must_use]
    pub fn reconditions(&self, i: u64) -> bool {
        i > 0 && self.recondition.is_due(i)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_schedule_s_last_and_next_due_steps_agree_with_a_scan() {
        let mut config = TrialConfig::default();
        config.multirotor.mpc.start_offset_secs = 0.007;
        config.platform.mpc.start_offset_secs = 0.0;
        let s = Schedule::of(&config);
        for agent in [AgentKind::Multirotor, AgentKind::Platform] {
            for i in 0..400 {
                let last = (0..=i).rev().find(|&j| s.is_due(agent, j));
                assert_eq!(s.last_due(agent, i), last, "{agent:?} last at {i}");
                let next = (i..).find(|&j| s.is_due(agent, j)).unwrap();
                assert_eq!(s.next_due(agent, i), next, "{agent:?} next at {i}");
            }
        }
        assert!(s.is_due(AgentKind::Multirotor, 7) && !s.is_due(AgentKind::Multirotor, 0));
        for i in 0..100 {
            assert_eq!(
                s.last_sense(i),
                (0..=i).rev().find(|&j| s.senses(j)).unwrap()
            );
        }
    }

    #[test]
    fn poses_come_at_exactly_240_hz_by_accumulated_time() {
        // 240 Hz on a 1 ms step: 4 or 5 steps apart, 2400 samples in 10 s (a period
        // rounded to 4 steps gave 2500), the k-th on step ⌈k / 0.24⌉.
        let s = Schedule::of(&TrialConfig::default());
        let steps: Vec<u64> = (0..100_000).filter(|&i| s.senses(i)).collect();
        assert_eq!(steps.len(), 24_000);
        assert_eq!(&steps[..7], &[0, 5, 9, 13, 17, 21, 25]);
        for (k, &i) in steps.iter().enumerate() {
            assert_eq!(i, (k as u64 * 25).div_ceil(6), "sample {k}");
            assert_eq!(s.sensing().step_of(k as u64), i);
            assert!(s.sensing().time_of(k as u64) <= s.time_secs(i) + 1e-12);
        }
        for i in 0..2000 {
            assert_eq!(
                s.last_sense(i),
                (0..=i).rev().find(|&j| s.senses(j)).unwrap(),
                "step {i}"
            );
            assert_eq!(
                s.sensing().next_due(i),
                (i..).find(|&j| s.senses(j)).unwrap()
            );
        }
        // Rates that divide the step keep their whole periods (the MPCs: 20 and 100 steps).
        let mr: Vec<u64> = (0..1000)
            .filter(|&i| s.is_due(AgentKind::Multirotor, i))
            .collect();
        assert_eq!(mr, (0..50).map(|k| 20 * k).collect::<Vec<_>>());
        let pf: Vec<u64> = (0..1000)
            .filter(|&i| s.is_due(AgentKind::Platform, i))
            .collect();
        assert_eq!(pf, (0..10).map(|k| 5 + 100 * k).collect::<Vec<_>>());
        // Faster than the step: every step.
        let fast = Periodic::new(5000.0, 1e-3, 3);
        assert!((3..50).all(|i| fast.is_due(i)) && !fast.is_due(2));
    }
}
