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

/// The multirotor's attitude `R = R_y(θ) R_x(φ)` (yaw held at 0), row-major: its third
/// column is the thrust direction `(cosφ sinθ, −sinφ, cosφ cosθ)` of MODEL.md §2.1.
#[must_use]
pub fn body_rotation(roll_rad: f64, pitch_rad: f64) -> [[f64; 3]; 3] {
    let (sf, cf) = roll_rad.sin_cos();
    let (st, ct) = pitch_rad.sin_cos();
    [
        [ct, st * sf, st * cf],
        [0.0, cf, -sf],
        [-st, ct * sf, ct * cf],
    ]
}

/// The unit quaternion `[x, y, z, w]` of a rotation matrix (row-major), with `w ≥ 0`.
/// A matrix with non-finite entries gives the identity.
#[must_use]
pub fn quaternion_xyzw(r: &[[f64; 3]; 3]) -> [f64; 4] {
    if r.iter().flatten().any(|v| !v.is_finite()) {
        return [0.0, 0.0, 0.0, 1.0];
    }
    // Shepperd: divide by the largest of the four candidates.
    let tr = r[0][0] + r[1][1] + r[2][2];
    let q = if tr >= r[0][0].max(r[1][1]).max(r[2][2]) {
        let s = 2.0 * (1.0 + tr).max(0.0).sqrt();
        [
            (r[2][1] - r[1][2]) / s,
            (r[0][2] - r[2][0]) / s,
            (r[1][0] - r[0][1]) / s,
            s / 4.0,
        ]
    } else if r[0][0] >= r[1][1] && r[0][0] >= r[2][2] {
        let s = 2.0 * (1.0 + r[0][0] - r[1][1] - r[2][2]).max(0.0).sqrt();
        [
            s / 4.0,
            (r[0][1] + r[1][0]) / s,
            (r[0][2] + r[2][0]) / s,
            (r[2][1] - r[1][2]) / s,
        ]
    } else if r[1][1] >= r[2][2] {
        let s = 2.0 * (1.0 + r[1][1] - r[0][0] - r[2][2]).max(0.0).sqrt();
        [
            (r[0][1] + r[1][0]) / s,
            s / 4.0,
            (r[1][2] + r[2][1]) / s,
            (r[0][2] - r[2][0]) / s,
        ]
    } else {
        let s = 2.0 * (1.0 + r[2][2] - r[0][0] - r[1][1]).max(0.0).sqrt();
        [
            (r[0][2] + r[2][0]) / s,
            (r[1][2] + r[2][1]) / s,
            s / 4.0,
            (r[1][0] - r[0][1]) / s,
        ]
    };
    let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
    let sign = if q[3] < 0.0 { -1.0 } else { 1.0 };
    q.map(|v| sign * v / n)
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

    fn mul(a: &[[f64; 3]; 3], b: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
        let mut c = [[0.0; 3]; 3];
        for i in 0..3 {
            for j in 0..3 {
                c[i][j] = (0..3).map(|k| a[i][k] * b[k][j]).sum();
            }
        }
        c
    }

    /// The rotation matrix of a unit quaternion `[x, y, z, w]`.
    fn matrix_of(q: [f64; 4]) -> [[f64; 3]; 3] {
        let [x, y, z, w] = q;
        [
            [
                1.0 - 2.0 * (y * y + z * z),
                2.0 * (x * y - z * w),
                2.0 * (x * z + y * w),
            ],
            [
                2.0 * (x * y + z * w),
                1.0 - 2.0 * (x * x + z * z),
                2.0 * (y * z - x * w),
            ],
            [
                2.0 * (x * z - y * w),
                2.0 * (y * z + x * w),
                1.0 - 2.0 * (x * x + y * y),
            ],
        ]
    }

    #[test]
    fn quaternions_reproduce_the_pad_and_body_rotations() {
        // Every branch of Shepperd's method: near identity, and half-turns about x, y, z.
        let mut cases = vec![];
        for &(psi, a, b) in &[
            (0.0, 0.0, 0.0),
            (0.3, -0.4, 0.2),
            (3.0, 0.1, -0.05),
            (-2.5, 1.0, 0.9),
            (0.0, 0.0, 3.1),
            (0.0, 3.1, 0.0),
            (std::f64::consts::PI, 0.0, 0.0),
        ] {
            let plane = dmpc::models::PadPlane {
                centre: [0.0, 0.0, 1.0],
                heading_rad: psi,
                attitude: [a, b],
            };
            cases.push(plane.rotation());
        }
        cases.push(body_rotation(0.4, -0.3));
        for r in cases {
            let q = quaternion_xyzw(&r);
            assert!(q[3] >= 0.0);
            let back = matrix_of(q);
            for i in 0..3 {
                for j in 0..3 {
                    assert!((back[i][j] - r[i][j]).abs() < 1e-12, "{r:?} vs {back:?}");
                }
            }
        }
        let id = quaternion_xyzw(&[[f64::NAN; 3]; 3]);
        assert!(
            id.iter()
                .zip([0.0, 0.0, 0.0, 1.0])
                .all(|(a, b)| (a - b).abs() < 1e-15)
        );
    }

    #[test]
    fn body_rotation_is_pitch_after_roll_and_tilts_the_thrust_as_the_model() {
        let (phi, theta) = (0.3f64, -0.2f64);
        let r = body_rotation(phi, theta);
        let ez = [r[0][2], r[1][2], r[2][2]];
        let want = [phi.cos() * theta.sin(), -phi.sin(), phi.cos() * theta.cos()];
        for i in 0..3 {
            assert!((ez[i] - want[i]).abs() < 1e-15);
        }
        let ry = body_rotation(0.0, theta);
        let rx = body_rotation(phi, 0.0);
        let p = mul(&ry, &rx);
        for i in 0..3 {
            for j in 0..3 {
                assert!((p[i][j] - r[i][j]).abs() < 1e-15);
            }
        }
    }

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
