//! The rerun SDK behind [`super::Recorder`]: see the module documentation of
//! [`super`] for the entities.

use std::path::Path;
use std::time::Duration;

use anyhow::{Context, Result, anyhow, bail};
use dmpc::TrialResult;
use dmpc::agent::{AbortReason, CommandSource, LandingPhase};
use dmpc::models::PadPlane;
use dmpc::sim::{Sample, TrialObserver};
use rerun::blueprint::components::{PanelState, PlayState};
use rerun::blueprint::{
    Blueprint, BlueprintPanel, ContainerLike, Horizontal, SelectionPanel, Spatial3DView, Tabs,
    TextDocumentView, TextLogView, TimePanel, TimeSeriesView, Vertical,
};
use rerun::components::TextLogLevel;
use rerun::sink::{FileSink, GrpcSink, LogSink};
use rerun::{
    AsComponents, Boxes3D, Color, FillMode, LineStrips3D, Points3D, Quaternion, RecordingStream,
    RecordingStreamBuilder, Scalars, SeriesLines, TextDocument, TextLog, Transform3D,
    TransformAxes3D, ViewCoordinates,
};

use dmpc::rotation::{Mat3, matrix_from_rpy, quaternion_of_matrix, rot_z, to_xyzw};

use super::{Hull, Recorder, Scene, goal_distance_m, result_markdown};

/// The flown path is logged every this many samples (10 Hz at the 50 Hz samples). It is the
/// whole path each time, so a 30 s recording holds about 300 × 750 points (2.7 MB) of path
/// rather than the 13.5 MB of logging it at every sample.
const PATH_EVERY_SAMPLES: usize = 5;
/// The application id the viewer groups recordings by.
const APP_ID: &str = "dmpc";
/// The timeline every event is logged on.
pub(crate) const TIMELINE: &str = "sim_time";
/// How long [`Recorder::finish`] waits for the sinks to drain.
const FLUSH_TIMEOUT: Duration = Duration::from_secs(30);

const MULTIROTOR_COLOUR: [u8; 3] = [230, 120, 20];
const PLATFORM_COLOUR: [u8; 3] = [30, 140, 230];
const PAD_COLOUR: [u8; 4] = [90, 200, 120, 200];
const CARRIER_COLOUR: [u8; 4] = [110, 110, 120, 255];
const HULL_COLOUR: [u8; 4] = [235, 235, 225, 255];
const SEA_COLOUR: [u8; 4] = [40, 90, 160, 70];

/// Multirotor body half sizes (a Crazyflie's frame, a little enlarged to be seen), m.
const BODY_HALF: [f32; 3] = [0.06, 0.06, 0.015];
/// Carrier chassis half sizes (Husky: 0.99 × 0.67 × 0.39 m), m.
const CHASSIS_HALF: [f32; 3] = [0.495, 0.335, 0.195];
/// Pad thickness drawn, m.
const PAD_THICKNESS: f32 = 0.01;
/// The hull's freeboard drawn at sea, as a fraction of its draft (a drawing choice: the
/// response model needs only the draft).
const FREEBOARD_PER_DRAFT: f32 = 1.0;

/// A rerun recording stream fed by the trial's observer calls.
pub(crate) struct RerunRecorder {
    rec: Option<RecordingStream>,
    scene: Scene,
    /// The first logging error; reported by `finish` (the observer's methods cannot fail).
    error: Option<anyhow::Error>,
    phase: Option<LandingPhase>,
    sources: [CommandSource; 2],
    path: Vec<[f32; 3]>,
    last_t: f64,
}

impl std::fmt::Debug for RerunRecorder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RerunRecorder")
            .field("scene", &self.scene)
            .field("samples", &self.path.len())
            .finish_non_exhaustive()
    }
}

/// A gRPC URL from `rerun+http://…/proxy` or `HOST:PORT`.
fn grpc_url(addr: &str) -> String {
    if addr.contains("://") {
        addr.to_owned()
    } else {
        format!("rerun+http://{addr}/proxy")
    }
}

fn grpc_sink(url: &str) -> Result<GrpcSink> {
    let uri: rerun::external::re_uri::RedapUri = url
        .parse()
        .with_context(|| format!("`{url}` is not a rerun gRPC address"))?;
    let rerun::external::re_uri::RedapUri::Proxy(proxy) = uri else {
        bail!("`{url}` is not a viewer's proxy address (rerun+http://HOST:PORT/proxy)");
    };
    Ok(GrpcSink::new(proxy))
}

/// A colour from its unmultiplied `[r, g, b, a]`.
fn rgba([r, g, b, a]: [u8; 4]) -> Color {
    Color::from_unmultiplied_rgba(r, g, b, a)
}

fn f32s<const N: usize>(v: [f64; N]) -> [f32; N] {
    v.map(|x| x as f32)
}

/// rerun's quaternion (scalar last, `[x, y, z, w]`) of a rotation matrix.
fn quaternion(r: &Mat3) -> Quaternion {
    Quaternion::from_xyzw(f32s(to_xyzw(quaternion_of_matrix(r))))
}

/// The default layout: the 3D world on the left, the time series, the event log and the
/// result on the right.
fn blueprint() -> Blueprint {
    let series = |name: &str, path: &str| -> ContainerLike {
        TimeSeriesView::new(name)
            .with_origin("plots")
            .with_contents([path])
            .into()
    };
    let right = Vertical::new([
        series("tilt (deg)", "plots/tilt_deg"),
        TimeSeriesView::new("height above deck, deck heave (m)")
            .with_origin("plots")
            .with_contents(["plots/height_above_deck_m", "plots/deck_heave_m"])
            .into(),
        series("goal distance |g^m_xy − g^s| (m)", "plots/goal_distance_m"),
        series("solve time (µs)", "plots/solve_time_us/**"),
        series("landing phase (0 approach, 1 descent)", "plots/phase"),
        Tabs::new([
            TextLogView::new("events")
                .with_origin("events")
                .with_contents(["events"])
                .into(),
            TextDocumentView::new("result")
                .with_origin("result")
                .with_contents(["result"])
                .into(),
        ])
        .into(),
    ]);
    Blueprint::new(
        Horizontal::new([
            Spatial3DView::new("world")
                .with_origin("world")
                .with_contents(["world/**"])
                .into(),
            right.into(),
        ])
        .with_column_shares([0.6, 0.4]),
    )
    // Open on simulated time at the latest data (the whole trial, for a file; live, for a
    // stream), the panels folded to leave the room to the views.
    .with_time_panel(
        TimePanel::new()
            .with_state(PanelState::Collapsed)
            .with_timeline(TIMELINE)
            .with_play_state(PlayState::Following),
    )
    .with_blueprint_panel(BlueprintPanel::new().with_state(PanelState::Collapsed))
    .with_selection_panel(SelectionPanel::new().with_state(PanelState::Collapsed))
}

impl RerunRecorder {
    /// Opens the sinks and logs the static part of the scene.
    pub(crate) fn open(
        scene: Scene,
        rrd: Option<&Path>,
        spawn: bool,
        connect: Option<&str>,
    ) -> Result<Self> {
        let mut sinks: Vec<Box<dyn LogSink>> = Vec::new();
        if let Some(path) = rrd {
            let sink = FileSink::new(path)
                .with_context(|| format!("creating the recording {}", path.display()))?;
            sinks.push(Box::new(sink));
        }
        if spawn {
            let info = rerun::spawn(&rerun::SpawnOptions::default()).context(
                "spawning a rerun viewer (is `rerun` on PATH? pip install rerun-sdk==0.36.3)",
            )?;
            let url = format!("rerun+http://127.0.0.1:{}/proxy", info.port);
            sinks.push(Box::new(grpc_sink(&url)?));
        }
        if let Some(addr) = connect {
            sinks.push(Box::new(grpc_sink(&grpc_url(addr))?));
        }
        if sinks.is_empty() {
            bail!("a recording needs a destination: --rrd FILE, --spawn or --connect ADDR");
        }
        let rec = RecordingStreamBuilder::new(APP_ID)
            .with_default_blueprint(blueprint())
            .set_sinks(sinks)
            .context("starting the rerun recording stream")?;
        // Only simulated time: the SDK's wall-clock timeline would differ between runs.
        rec.set_log_time_enabled(false);
        let mut r = Self {
            rec: Some(rec),
            scene,
            error: None,
            phase: None,
            sources: [CommandSource::Solver; 2],
            path: Vec::new(),
            last_t: 0.0,
        };
        r.log_static_scene()?;
        Ok(r)
    }

    fn stream(&self) -> Result<&RecordingStream> {
        self.rec
            .as_ref()
            .ok_or_else(|| anyhow!("the recording is already finished"))
    }

    fn log(&self, entity: &str, what: &impl AsComponents) -> Result<()> {
        self.stream()?
            .log(entity, what)
            .with_context(|| format!("logging {entity}"))
    }

    fn log_static(&self, entity: &str, what: &impl AsComponents) -> Result<()> {
        self.stream()?
            .log_static(entity, what)
            .with_context(|| format!("logging {entity}"))
    }

    /// Keeps the first error of an observer call for `finish`.
    fn keep(&mut self, r: Result<()>) {
        if let Err(e) = r
            && self.error.is_none()
        {
            self.error = Some(e);
        }
    }

    fn set_time(&mut self, t_secs: f64) -> Result<()> {
        let t = if t_secs.is_finite() {
            t_secs.max(0.0)
        } else {
            self.last_t
        };
        self.last_t = self.last_t.max(t);
        self.stream()?.set_duration_secs(TIMELINE, t);
        Ok(())
    }

    fn log_static_scene(&mut self) -> Result<()> {
        self.log_static("world", &ViewCoordinates::RIGHT_HAND_Z_UP())?;
        let a = self.scene.arena_half_width_m as f32;
        self.log_static(
            "world/arena",
            &LineStrips3D::new([[
                [-a, -a, 0.0],
                [a, -a, 0.0],
                [a, a, 0.0],
                [-a, a, 0.0],
                [-a, -a, 0.0],
            ]])
            .with_colors([Color::from_rgb(160, 160, 160)])
            .with_radii([0.005]),
        )?;
        // Shapes fixed in their entity's frame; the frames move with the samples.
        self.log_static(
            "world/multirotor",
            &Boxes3D::from_half_sizes([BODY_HALF])
                .with_colors([Color::from_rgb(40, 40, 40)])
                .with_fill_mode(FillMode::Solid),
        )?;
        self.log_static("world/multirotor", &TransformAxes3D::new(0.15))?;
        match self.scene.hull {
            Some(hull) => self.log_static_vessel(&hull)?,
            None => self.log_static_husky()?,
        }
        let h = 0.5 * self.scene.pad_side_m as f32;
        // The top face is the pad's plane through its centre.
        self.log_static(
            "world/pad",
            &Boxes3D::from_centers_and_half_sizes(
                [[0.0, 0.0, -0.5 * PAD_THICKNESS]],
                [[h, h, 0.5 * PAD_THICKNESS]],
            )
            .with_colors([rgba(PAD_COLOUR)])
            .with_fill_mode(FillMode::Solid),
        )?;
        for (path, name, colour) in [
            ("plots/tilt_deg", "tilt (deg)", [200, 60, 60]),
            (
                "plots/height_above_deck_m",
                "height above deck (m)",
                [60, 60, 200],
            ),
            (
                "plots/goal_distance_m",
                "|g^m_xy − g^s| (m)",
                [120, 60, 160],
            ),
            (
                "plots/solve_time_us/multirotor",
                "multirotor (µs)",
                MULTIROTOR_COLOUR,
            ),
            (
                "plots/solve_time_us/platform",
                "platform (µs)",
                PLATFORM_COLOUR,
            ),
            ("plots/phase", "phase", [60, 160, 60]),
        ] {
            self.log_static(
                path,
                &SeriesLines::new()
                    .with_names([name])
                    .with_colors([Color::from_rgb(colour[0], colour[1], colour[2])]),
            )?;
        }
        Ok(())
    }

    /// The Husky's chassis and the mast from its top to just below the pad, in the
    /// carrier's frame (at `(x, y)` on the ground, heading `ψ`).
    fn log_static_husky(&self) -> Result<()> {
        let zd = self.scene.deck_height_m as f32;
        // The mast from the chassis top to just below the pad.
        let mast_bottom = 2.0 * CHASSIS_HALF[2];
        let mast_top = (zd - PAD_THICKNESS).max(mast_bottom);
        self.log_static(
            "world/carrier",
            &Boxes3D::from_centers_and_half_sizes(
                [
                    [0.0, 0.0, CHASSIS_HALF[2]],
                    [0.0, 0.0, 0.5 * (mast_bottom + mast_top)],
                ],
                [CHASSIS_HALF, [0.05, 0.05, 0.5 * (mast_top - mast_bottom)]],
            )
            .with_colors([rgba(CARRIER_COLOUR)])
            .with_fill_mode(FillMode::Solid),
        )
    }

    /// At sea: the hull (the response model's box, `L × B`, from its draft below the mean
    /// water line to its drawn freeboard above) and a mast to the pad, in the pad's frame,
    /// so the hull moves rigidly with the deck; the deck heave's series style; and the
    /// mean water surface.
    fn log_static_vessel(&self, hull: &Hull) -> Result<()> {
        let zd = self.scene.deck_height_m as f32;
        let draft = hull.draft_m as f32;
        let freeboard = FREEBOARD_PER_DRAFT * draft;
        let [xb, yb] = hull.pad_from_flotation_m.map(|v| v as f32);
        // The pad's frame has its origin at the pad's centre, zd above the mean water line.
        let keel = -zd - draft;
        let top = -zd + freeboard;
        let mast_top = (-PAD_THICKNESS).max(top);
        self.log_static(
            "world/carrier",
            &Boxes3D::from_centers_and_half_sizes(
                [
                    [-xb, -yb, 0.5 * (keel + top)],
                    [0.0, 0.0, 0.5 * (top + mast_top)],
                ],
                [
                    [
                        0.5 * hull.length_m as f32,
                        0.5 * hull.beam_m as f32,
                        0.5 * (top - keel),
                    ],
                    [0.05, 0.05, 0.5 * (mast_top - top)],
                ],
            )
            .with_colors([rgba(HULL_COLOUR)])
            .with_fill_mode(FillMode::Solid),
        )?;
        self.log_static(
            "plots/deck_heave_m",
            &SeriesLines::new()
                .with_names(["deck heave (m)"])
                .with_colors([Color::from_rgb(20, 150, 170)]),
        )?;
        let a = self.scene.arena_half_width_m as f32;
        self.log_static(
            "world/sea",
            &Boxes3D::from_centers_and_half_sizes([[0.0, 0.0, -0.001]], [[a, a, 0.001]])
                .with_colors([rgba(SEA_COLOUR)])
                .with_fill_mode(FillMode::Solid),
        )
    }

    fn event(&self, level: &str, text: String) -> Result<()> {
        self.log(
            "events",
            &TextLog::new(text).with_level(TextLogLevel::from(level)),
        )
    }

    /// The flown path so far (logged as it grows, so scrubbing shows it up to then).
    fn log_path(&self) -> Result<()> {
        self.log(
            "world/multirotor_path",
            &LineStrips3D::new([self.path.clone()])
                .with_radii([0.003])
                .with_colors([Color::from_rgb(200, 200, 200)]),
        )
    }

    fn log_sample(&mut self, s: &Sample) -> Result<()> {
        self.set_time(s.t_secs)?;
        let m = &s.multirotor;
        let p = f32s([m[0], m[1], m[2]]);
        self.path.push(p);
        if self.path.len() % PATH_EVERY_SAMPLES == 1 {
            self.log_path()?;
        }
        self.log(
            "world/multirotor",
            &Transform3D::from_translation_rotation(
                p,
                quaternion(&matrix_from_rpy(m[6], m[7], 0.0)),
            ),
        )?;
        let [x, y, psi] = s.platform;
        let zd = self.scene.deck_height_m;
        // At sea the deck heaves: the pad rides on it.
        let plane = PadPlane {
            centre: [x, y, zd + s.deck_heave_m],
            heading_rad: psi,
            attitude: s.pad,
        };
        let pad_pose = Transform3D::from_translation_rotation(
            f32s(plane.centre),
            quaternion(&plane.rotation()),
        );
        if self.scene.hull.is_some() {
            // The hull is rigid with the deck.
            self.log("world/carrier", &pad_pose)?;
            self.log("plots/deck_heave_m", &Scalars::single(s.deck_heave_m))?;
        } else {
            self.log(
                "world/carrier",
                &Transform3D::from_translation_rotation(f32s([x, y, 0.0]), quaternion(&rot_z(psi))),
            )?;
        }
        self.log("world/pad", &pad_pose)?;
        let g = s.multirotor_goal;
        self.log(
            "world/goals/multirotor",
            &Points3D::new([f32s(g)])
                .with_radii([0.025])
                .with_colors([Color::from_rgb(
                    MULTIROTOR_COLOUR[0],
                    MULTIROTOR_COLOUR[1],
                    MULTIROTOR_COLOUR[2],
                )]),
        )?;
        let gs = s.platform_goal;
        self.log(
            "world/goals/platform",
            &Points3D::new([f32s([gs[0], gs[1], zd])])
                .with_radii([0.025])
                .with_colors([Color::from_rgb(
                    PLATFORM_COLOUR[0],
                    PLATFORM_COLOUR[1],
                    PLATFORM_COLOUR[2],
                )]),
        )?;
        self.log("plots/tilt_deg", &Scalars::single(s.tilt_deg))?;
        self.log(
            "plots/height_above_deck_m",
            &Scalars::single(s.height_above_deck_m),
        )?;
        self.log(
            "plots/goal_distance_m",
            &Scalars::single(goal_distance_m(g, gs)),
        )?;
        let phase = match s.phase {
            LandingPhase::Approach => 0.0,
            LandingPhase::Descent => 1.0,
        };
        self.log("plots/phase", &Scalars::single(phase))?;
        if self.phase != Some(s.phase) {
            if self.phase.is_some() {
                let text = match s.phase {
                    LandingPhase::Descent => format!("landing allowed at {:.3} s", s.t_secs),
                    LandingPhase::Approach => format!("back to the approach at {:.3} s", s.t_secs),
                };
                self.event(TextLogLevel::INFO, text)?;
            }
            self.phase = Some(s.phase);
        }
        Ok(())
    }

    fn log_solve(
        &mut self,
        agent: usize,
        t_secs: f64,
        predicted: Vec<[f32; 3]>,
        solve_us: f64,
        source: CommandSource,
    ) -> Result<()> {
        self.set_time(t_secs)?;
        let (name, colour) = if agent == 0 {
            ("multirotor", MULTIROTOR_COLOUR)
        } else {
            ("platform", PLATFORM_COLOUR)
        };
        if !predicted.is_empty() {
            self.log(
                &format!("world/plans/{name}"),
                &LineStrips3D::new([predicted])
                    .with_radii([0.006])
                    .with_colors([Color::from_rgb(colour[0], colour[1], colour[2])]),
            )?;
        }
        if solve_us.is_finite() {
            self.log(
                &format!("plots/solve_time_us/{name}"),
                &Scalars::single(solve_us),
            )?;
        }
        if source != self.sources[agent] {
            let (level, what) = match source {
                CommandSource::Solver => (TextLogLevel::INFO, "the solver again"),
                CommandSource::PreviousPlan => {
                    (TextLogLevel::WARN, "the previous plan (solve failed)")
                }
                CommandSource::SafeAction => (
                    TextLogLevel::WARN,
                    "the safe action (solve failed, no plan left)",
                ),
            };
            self.event(
                level,
                format!("{name} commanded by {what} at {t_secs:.3} s"),
            )?;
            self.sources[agent] = source;
        }
        Ok(())
    }

    fn log_result(&mut self, result: &TrialResult) -> Result<()> {
        let end = if result.sim_duration_secs.is_finite() {
            result.sim_duration_secs.max(self.last_t)
        } else {
            self.last_t
        };
        if result.touchdown_time_secs.is_finite() {
            self.set_time(result.touchdown_time_secs)?;
            let c = if result.success {
                Color::from_rgb(40, 200, 40)
            } else {
                Color::from_rgb(220, 30, 30)
            };
            self.log(
                "world/touchdown",
                &Points3D::new([f32s(result.touchdown_world_m)])
                    .with_radii([0.03])
                    .with_colors([c])
                    .with_labels([format!("touchdown: {:?}", result.outcome)]),
            )?;
        }
        self.set_time(end)?;
        if !self.path.is_empty() {
            self.log_path()?;
        }
        let level = if result.success {
            TextLogLevel::INFO
        } else {
            TextLogLevel::WARN
        };
        self.event(
            level,
            format!(
                "{:?}: {} (tilt {:.2}°, {:.3} m/s)",
                result.outcome,
                result.reason(),
                result.touchdown_tilt_deg,
                result.touchdown_speed_m_s
            ),
        )?;
        self.log(
            "result",
            &TextDocument::from_markdown(result_markdown(result)),
        )
    }
}

impl TrialObserver for RerunRecorder {
    fn sample(&mut self, sample: &Sample) {
        let r = self.log_sample(sample);
        self.keep(r);
    }

    fn multirotor_solve(
        &mut self,
        t_secs: f64,
        predicted: &[[f64; 3]],
        solve_us: f64,
        source: CommandSource,
    ) {
        let pts = predicted.iter().map(|p| f32s(*p)).collect();
        let r = self.log_solve(0, t_secs, pts, solve_us, source);
        self.keep(r);
    }

    fn platform_solve(
        &mut self,
        t_secs: f64,
        predicted: &[[f64; 2]],
        solve_us: f64,
        source: CommandSource,
    ) {
        let zd = self.scene.deck_height_m as f32;
        let pts = predicted
            .iter()
            .map(|p| [p[0] as f32, p[1] as f32, zd])
            .collect();
        let r = self.log_solve(1, t_secs, pts, solve_us, source);
        self.keep(r);
    }

    fn abort(&mut self, t_secs: f64, reason: AbortReason) {
        let r = self.set_time(t_secs).and_then(|()| {
            let why = match reason {
                AbortReason::StaleGoal => "the platform's goal is stale",
                AbortReason::LandingNotPossible => {
                    "the platform no longer reports landing possible"
                }
                AbortReason::SolverFailure => "the solver failed during the descent",
                AbortReason::MapUncertain => {
                    "the map has too few measurements near the landing point and phase"
                }
                AbortReason::UnsafeTouchdown => {
                    "the plan's touchdown would exceed the speed or friction margin"
                }
            };
            self.event(
                TextLogLevel::WARN,
                format!("descent aborted at {t_secs:.3} s: {why}"),
            )
        });
        self.keep(r);
    }
}

impl Recorder for RerunRecorder {
    fn as_observer(&mut self) -> &mut dyn TrialObserver {
        self
    }

    fn finish(&mut self, result: &TrialResult) -> Result<()> {
        if let Some(e) = self.error.take() {
            return Err(e.context("recording the trial"));
        }
        self.log_result(result)?;
        let rec = self
            .rec
            .take()
            .ok_or_else(|| anyhow!("the recording is already finished"))?;
        rec.flush_with_timeout(FLUSH_TIMEOUT)
            .map_err(|e| anyhow!("{e}"))
            .context("flushing the rerun recording")?;
        // Dropping the stream closes the sinks; the file sink writes its footer then.
        drop(rec);
        Ok(())
    }
}
