//! The two agents (MODEL.md §5): each solves its own OCP at its own rate from its own pose
//! measurement and the last goal received from the other, and sends its goal back.
//!
//! - [`MultirotorAgent`] (`multirotor.rs`) runs the landing logic of MODEL.md §6
//!   ([`LandingPhase`]): it approaches at the holding altitude, latches into the descent when
//!   the platform's fresh "landing possible", its own distance to its goal and the landing
//!   gate (`gate.rs`) allow, and aborts it on a stale goal, the platform's "not possible",
//!   a solver failure, lost evidence or the touchdown guard (`touchdown.rs`). The deck's
//!   measured motion at sea is kept in `deck.rs`.
//! - [`PlatformAgent`] (`platform.rs`) drives the carrier toward the multirotor's goal with
//!   the map's cost and reports "landing possible".
//!
//! A failed solve never stops an agent (`solve.rs`): it falls back to the previous plan,
//! shifted to the current time, while that plan lasts, and then to a safe action (the
//! multirotor holds the holding altitude by the PD law of [`safe_hold_input`], the platform
//! stops); every failure is counted in [`SolveStats`].
//!
//! The files import only downwards: `solve`, `safe_action`, `deck` and `gate` are leaves,
//! `touchdown` uses `gate` and `solve`, `multirotor` and `platform` use those, and this
//! file only re-exports.

mod deck;
mod gate;
mod multirotor;
mod platform;
mod safe_action;
mod solve;
mod touchdown;

pub use deck::{HEAVE_CREST_WINDOW_SECS, HEAVE_RATE_WINDOW_SECS};
pub use gate::PHI_OPEN_FLOOR_DEG;
pub use multirotor::{AbortReason, GiveUp, LandingPhase, MultirotorAgent, MultirotorDecision};
pub use platform::{HEADING_SETTLED_RAD, PlatformAgent, PlatformDecision};
pub use safe_action::{safe_altitude_input, safe_hold_input};
pub use solve::{CommandSource, SolveStats};
pub use touchdown::{GUARD_FRICTION_FRACTION, GUARD_LOOKAHEAD_SECS, GUARD_SPEED_FRACTION};
