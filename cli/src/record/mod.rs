//! Rerun recordings of a trial (`--rrd FILE`, `--spawn`, `--connect ADDR`), behind the
//! `rerun` cargo feature.
//!
//! The recording is on one timeline, `sim_time` (seconds of simulated trial time, set from
//! each event's trial time; the SDK's wall-clock `log_time` is switched off), and holds:
//!
//! | entity | archetype | what |
//! | --- | --- | --- |
//! | `world` | `ViewCoordinates` | right-handed, z up (static) |
//! | `world/arena` | `LineStrips3D` | the arena's outline on the ground (static) |
//! | `world/multirotor` | `Transform3D`, `Boxes3D`, `TransformAxes3D` | body at `p`, rotated by roll/pitch, with its axes |
//! | `world/multirotor_path` | `LineStrips3D` | the flown path, at the end |
//! | `world/carrier` | `Transform3D`, `Boxes3D` | chassis and mast at `(x, y)`, heading `ψ`; at sea the vessel's hull and mast, rigid with the pad (heave, roll, pitch) |
//! | `world/sea` | `Boxes3D` | at sea, the mean water surface (static) |
//! | `world/pad` | `Transform3D`, `Boxes3D` | the pad at deck height, rotated by `R_z(ψ) R_y(α) R_x(β)` |
//! | `world/goals/multirotor`, `world/goals/platform` | `Points3D` | both goals |
//! | `world/plans/multirotor`, `world/plans/platform` | `LineStrips3D` | predicted trajectories, at each solve |
//! | `world/touchdown` | `Points3D` | the contact point, at touchdown |
//! | `plots/tilt_deg`, `plots/height_above_deck_m`, `plots/goal_distance_m`, `plots/phase`, `plots/solve_time_us/{multirotor,platform}`, at sea `plots/deck_heave_m` | `Scalars` | time series |
//! | `events` | `TextLog` | landing allowed, aborts, fallbacks, the outcome |
//! | `result` | `TextDocument` | the `TrialResult` as a markdown table, at the end |

use std::path::Path;

use anyhow::Result;
use dmpc::TrialConfig;
use dmpc::TrialResult;
use dmpc::sim::TrialObserver;

#[cfg(feature = "rerun")]
mod rerun_recorder;

/// A recording in progress.
pub trait Recorder {
    /// The observer the trial reports to.
    fn as_observer(&mut self) -> &mut dyn TrialObserver;
    /// Logs the result and flushes.
    ///
    /// # Errors
    /// A failed write, or the first error met while recording.
    fn finish(&mut self, result: &TrialResult) -> Result<()>;
}

/// The fixed geometry of a trial's scene (what the samples do not carry).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Scene {
    /// Deck height `z_d`, m.
    pub deck_height_m: f64,
    /// Side of the square pad, m.
    pub pad_side_m: f64,
    /// Half width of the square arena, m.
    pub arena_half_width_m: f64,
    /// At sea, the vessel whose deck carries the pad (drawn in place of the Husky).
    pub hull: Option<Hull>,
}

/// The vessel's hull as drawn: the box of the response model (`sea.vessel`), rigid with
/// the deck, so it rolls, pitches and heaves with the pad.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hull {
    /// Length `L`, m.
    pub length_m: f64,
    /// Beam `B`, m.
    pub beam_m: f64,
    /// Draft `T`, m.
    pub draft_m: f64,
    /// The pad's place on the deck from the centre of flotation `[x_b, y_b]`, m.
    pub pad_from_flotation_m: [f64; 2],
}

impl Scene {
    /// The scene of a trial configuration.
    #[must_use]
    pub fn of(config: &TrialConfig) -> Self {
        Self {
            deck_height_m: config.platform.deck_height_m,
            pad_side_m: config.pad.side_m,
            arena_half_width_m: config.platform.arena_half_width_m(),
            hull: config.sea.as_ref().map(|sea| Hull {
                length_m: sea.vessel.length_m,
                beam_m: sea.vessel.beam_m,
                draft_m: sea.vessel.draft_m,
                pad_from_flotation_m: sea.vessel.pad_from_flotation_m,
            }),
        }
    }
}

impl Default for Scene {
    fn default() -> Self {
        Self::of(&TrialConfig::default())
    }
}

/// `|g^m_xy − g^s|`, m: how far apart the two agents' goals are in the plane.
#[must_use]
pub fn goal_distance_m(multirotor_goal: [f64; 3], platform_goal: [f64; 2]) -> f64 {
    (multirotor_goal[0] - platform_goal[0]).hypot(multirotor_goal[1] - platform_goal[1])
}

/// The trial result as a markdown document (a heading and a two-column table).
#[must_use]
pub fn result_markdown(result: &TrialResult) -> String {
    let mut out = format!(
        "# Trial result\n\n**{}** — {}\n\n| metric | value |\n| --- | --- |\n",
        if result.success { "success" } else { "failure" },
        result.reason()
    );
    for (k, v) in crate::trial_args::rows(result) {
        out.push_str(&format!(
            "| {} | {} |\n",
            k.replace('|', "\\|"),
            v.replace('|', "\\|")
        ));
    }
    out
}

/// Opens a recording to a file, a spawned viewer and/or a viewer at an address (any
/// combination; at least one).
///
/// `connect` is a rerun gRPC URL (`rerun+http://HOST:PORT/proxy`) or just `HOST:PORT`.
///
/// # Errors
/// In a build without the `rerun` feature, always; otherwise a file that cannot be
/// created, a viewer that cannot be spawned, or an address that does not parse.
#[cfg(not(feature = "rerun"))]
pub fn open(
    scene: &Scene,
    rrd: Option<&Path>,
    spawn: bool,
    connect: Option<&str>,
) -> Result<Box<dyn Recorder>> {
    let _ = (scene, rrd, spawn, connect);
    anyhow::bail!("this build has no rerun support: rebuild dmpc-cli with `--features rerun`")
}

/// Opens a recording to a file, a spawned viewer and/or a viewer at an address (any
/// combination; at least one).
///
/// `connect` is a rerun gRPC URL (`rerun+http://HOST:PORT/proxy`) or just `HOST:PORT`.
///
/// # Errors
/// No destination, a file that cannot be created, a viewer that cannot be spawned, or an
/// address that does not parse.
#[cfg(feature = "rerun")]
pub fn open(
    scene: &Scene,
    rrd: Option<&Path>,
    spawn: bool,
    connect: Option<&str>,
) -> Result<Box<dyn Recorder>> {
    Ok(Box::new(rerun_recorder::RerunRecorder::open(
        *scene, rrd, spawn, connect,
    )?))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn goal_distance_is_planar() {
        assert!((goal_distance_m([3.0, 4.0, 9.0], [0.0, 0.0]) - 5.0).abs() < 1e-15);
    }

    #[test]
    fn without_the_feature_opening_a_recording_is_an_error() {
        if cfg!(feature = "rerun") {
            return;
        }
        let e = open(&Scene::default(), Some(Path::new("x.rrd")), false, None)
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(e.contains("--features rerun"), "{e}");
    }
}
