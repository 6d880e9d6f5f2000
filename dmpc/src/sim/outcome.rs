//! How a trial ends: the [`Outcome`], the [`Touchdown`] on contact and its classification
//! by the vertical speed relative to the pad and the pad's tilt `φ` (MODEL.md §8):
//! too fast if `v_rel > v_td`, too steep if `tan φ > μ_s`, else a success.

use serde::{Deserialize, Serialize};

/// How a trial ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Outcome {
    /// On the pad, slow enough, flat enough.
    Success,
    /// The feet went below the deck outside the pad's footprint.
    MissedPad,
    /// On the pad, but the vertical speed relative to the pad was above the limit.
    TooFast,
    /// On the pad, but `tan φ_tilt > μ_s`: the vehicle would slide.
    TooSteep,
    /// No touchdown by the time limit.
    TimedOut,
    /// The multirotor gave up after `multirotor.max_aborted_descents` aborted descents
    /// (the trial ends there; [`TrialResult::gave_up`](super::TrialResult::gave_up) says why).
    GaveUp,
    /// On the moving deck, it slid while settling: the friction cone `|f_t| ≤ μ_s f_n`
    /// was left (realism `contact`).
    Slipped,
    /// On the moving deck, it tipped over while settling: the contact force left the
    /// footprint (realism `contact`).
    TippedOver,
    /// On the moving deck, the deck fell away faster than gravity while settling
    /// (`f_n ≤ 0`, realism `contact`).
    ThrownOff,
}

impl Outcome {
    /// `true` for [`Outcome::Success`].
    #[must_use]
    pub fn is_success(self) -> bool {
        self == Outcome::Success
    }

    /// A short human-readable reason.
    #[must_use]
    pub fn reason(self) -> &'static str {
        match self {
            Outcome::Success => "landed on the pad",
            Outcome::MissedPad => "feet below the deck outside the pad",
            Outcome::TooFast => "touchdown faster than the limit",
            Outcome::TooSteep => "pad tilted beyond the friction limit",
            Outcome::TimedOut => "no touchdown before the time limit",
            Outcome::GaveUp => "gave up after the bound on aborted descents",
            Outcome::Slipped => "slid on the moving deck while settling",
            Outcome::TippedOver => "tipped over on the moving deck while settling",
            Outcome::ThrownOff => "thrown off the moving deck while settling",
        }
    }
}

/// The outcome of a touchdown on the pad (MODEL.md §8): [`Outcome::TooFast`] if the vertical
/// speed relative to the pad `speed_m_s` (positive downward) exceeds the limit,
/// [`Outcome::TooSteep`] if `tan φ_tilt > μ_s` for the tilt `tilt_rad`, else
/// [`Outcome::Success`].
#[must_use]
pub fn classify_touchdown(
    touchdown: &crate::config::TouchdownConfig,
    speed_m_s: f64,
    tilt_rad: f64,
) -> Outcome {
    if speed_m_s > touchdown.max_speed_m_s {
        Outcome::TooFast
    } else if tilt_rad.tan() > touchdown.friction {
        Outcome::TooSteep
    } else {
        Outcome::Success
    }
}

/// The end of a trial on contact with the deck level.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Touchdown {
    /// How it ended (never [`Outcome::TimedOut`]).
    pub outcome: Outcome,
    /// Contact point, world, m (the feet, for a missed pad).
    pub world_m: [f64; 3],
    /// Contact point in the pad's frame `[x, y]`, m.
    pub pad_m: [f64; 2],
    /// Vertical speed relative to the pad, m/s (positive downward).
    pub speed_m_s: f64,
    /// Pad tilt, rad.
    pub tilt_rad: f64,
    /// Trial time, s.
    pub t_secs: f64,
}
