//! `dmpc-cli run --rrd FILE` (feature `rerun`): runs a default trial into a file, decodes
//! the file with the SDK's own decoder and checks every entity of the recording, its
//! timeline and the consistency of the logged values with the trial's result.
//!
//! If a `rerun` program (`pip install rerun-sdk==0.36.3`) is on PATH the file is also
//! checked by `rerun rrd verify`; without it that step is skipped (CI does not install the
//! 163 MB wheel: the decoding below is the test).

#![cfg(feature = "rerun")]
#![allow(clippy::unwrap_used)]

use std::collections::{BTreeMap, BTreeSet};
use std::io::BufReader;
use std::path::{Path, PathBuf};

use clap::Parser;
use dmpc_cli::Cli;
use dmpc_cli::record::{self, Scene};
use rerun::external::arrow::array::Array;
use rerun::external::re_log_encoding::DecoderApp;
use rerun::log::{Chunk, LogMsg};
use rerun::{ComponentIdentifier, StoreKind};

/// Everything read back from one recording.
#[derive(Debug, Default)]
struct Decoded {
    application_ids: BTreeSet<String>,
    blueprint_chunks: usize,
    /// Recording chunks only.
    chunks: Vec<Chunk>,
}

impl Decoded {
    fn read(path: &Path) -> Self {
        let file = std::fs::File::open(path).unwrap();
        let mut out = Self::default();
        for msg in DecoderApp::decode_eager(BufReader::new(file)).unwrap() {
            let msg = msg.unwrap();
            let store = msg.store_id().clone();
            if let LogMsg::ArrowMsg(_, arrow) = &msg {
                let chunk = Chunk::from_arrow_msg(arrow).unwrap();
                match store.kind() {
                    StoreKind::Recording => {
                        out.application_ids
                            .insert(store.application_id().to_string());
                        out.chunks.push(chunk);
                    }
                    StoreKind::Blueprint => out.blueprint_chunks += 1,
                }
            }
        }
        out
    }

    /// Entity → component → non-empty rows.
    fn rows(&self) -> BTreeMap<String, BTreeMap<String, usize>> {
        let mut m: BTreeMap<String, BTreeMap<String, usize>> = BTreeMap::new();
        for c in &self.chunks {
            let e = m.entry(c.entity_path().to_string()).or_default();
            for (id, col) in c.components().iter() {
                let a = &col.list_array;
                *e.entry(id.to_string()).or_default() += a.len() - a.null_count();
            }
        }
        m
    }

    /// Names of every timeline of the recording.
    fn timelines(&self) -> BTreeSet<String> {
        self.chunks
            .iter()
            .flat_map(|c| c.timelines().keys().map(|t| t.to_string()))
            .collect()
    }

    /// `(sim_time, value)` of every row of `component` on `entity`, time-sorted.
    fn series<C: rerun::Component + Clone>(
        &self,
        entity: &str,
        component: &'static str,
    ) -> Vec<(f64, C)> {
        let id = ComponentIdentifier::from(component);
        let mut out = vec![];
        for c in self
            .chunks
            .iter()
            .filter(|c| c.entity_path().to_string() == entity)
        {
            let times: Vec<f64> = match c.timelines().get(&"sim_time".into()) {
                Some(col) => col.times_raw().iter().map(|&ns| ns as f64 * 1e-9).collect(),
                None => vec![f64::NAN; c.num_rows()],
            };
            for (t, vals) in times.iter().zip(c.iter_component::<C>(id)) {
                for v in vals.iter() {
                    out.push((*t, v.clone()));
                }
            }
        }
        out.sort_by(|a, b| a.0.total_cmp(&b.0));
        out
    }
}

fn tmp(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name)
}

fn run(args: &[&str]) -> anyhow::Result<()> {
    let mut argv = vec!["dmpc-cli", "run"];
    argv.extend_from_slice(args);
    dmpc_cli::run(Cli::parse_from(argv))
}

#[test]
fn a_default_trial_records_the_scene_the_series_and_the_result() {
    let path = tmp("default-trial.rrd");
    let _ = std::fs::remove_file(&path);
    // What `run --rrd` does, with the result at hand.
    let config = dmpc::TrialConfig::default();
    let map = dmpc_cli::run::map_of(&config).unwrap();
    let mut recorder = record::open(&Scene::of(&config), Some(&path), false, None).unwrap();
    let result = dmpc::run_trial(&config, &map, recorder.as_observer()).unwrap();
    recorder.finish(&result).unwrap();
    drop(recorder);
    let size = std::fs::metadata(&path).unwrap().len();
    eprintln!(
        "{}: {size} bytes for {:.2} s of trial",
        path.display(),
        result.sim_duration_secs
    );

    let d = Decoded::read(&path);
    assert_eq!(d.application_ids, BTreeSet::from(["dmpc".to_string()]));
    assert!(d.blueprint_chunks > 0, "the default layout is in the file");
    // Simulated time only: no wall-clock `log_time`, no `log_tick`.
    assert_eq!(d.timelines(), BTreeSet::from(["sim_time".to_string()]));

    let rows = d.rows();
    let listing = format!("{rows:#?}");
    let has = |entity: &str, component: &str| -> usize {
        rows.get(entity)
            .and_then(|m| m.get(component))
            .copied()
            .unwrap_or_else(|| panic!("no {component} on {entity} in\n{listing}"))
    };
    // Static scene.
    assert_eq!(has("/world", "ViewCoordinates:xyz"), 1);
    assert_eq!(has("/world/arena", "LineStrips3D:strips"), 1);
    assert_eq!(has("/world/multirotor", "Boxes3D:half_sizes"), 1);
    assert_eq!(has("/world/multirotor", "TransformAxes3D:axis_length"), 1);
    assert_eq!(has("/world/carrier", "Boxes3D:half_sizes"), 1);
    assert_eq!(has("/world/pad", "Boxes3D:half_sizes"), 1);
    // One row per sample (50 Hz of simulated time, and one at the end).
    let samples = has("/world/multirotor", "Transform3D:translation");
    let expected = (result.sim_duration_secs * 50.0).floor() as usize;
    assert!(
        samples >= expected && samples <= expected + 2,
        "{samples} samples for {} s",
        result.sim_duration_secs
    );
    for (e, c) in [
        ("/world/multirotor", "Transform3D:quaternion"),
        ("/world/carrier", "Transform3D:translation"),
        ("/world/carrier", "Transform3D:quaternion"),
        ("/world/pad", "Transform3D:translation"),
        ("/world/pad", "Transform3D:quaternion"),
        ("/world/goals/multirotor", "Points3D:positions"),
        ("/world/goals/platform", "Points3D:positions"),
        ("/plots/tilt_deg", "Scalars:scalars"),
        ("/plots/height_above_deck_m", "Scalars:scalars"),
        ("/plots/goal_distance_m", "Scalars:scalars"),
        ("/plots/phase", "Scalars:scalars"),
    ] {
        assert_eq!(has(e, c), samples, "{e} {c}");
    }
    // Off the sea: the Husky, no water, no heave.
    assert!(!rows.contains_key("/world/sea"), "{listing}");
    assert!(!rows.contains_key("/plots/deck_heave_m"), "{listing}");
    // One plan and one solve time per solve.
    assert_eq!(
        has("/world/plans/multirotor", "LineStrips3D:strips"),
        result.multirotor_solves.count
    );
    assert_eq!(
        has("/plots/solve_time_us/multirotor", "Scalars:scalars"),
        result.multirotor_solves.count
    );
    assert_eq!(
        has("/world/plans/platform", "LineStrips3D:strips"),
        result.platform_solves.count
    );
    assert_eq!(
        has("/plots/solve_time_us/platform", "Scalars:scalars"),
        result.platform_solves.count
    );
    for series in [
        "tilt_deg",
        "height_above_deck_m",
        "goal_distance_m",
        "phase",
    ] {
        assert_eq!(has(&format!("/plots/{series}"), "SeriesLines:names"), 1);
    }
    // The end.
    assert!(result.touchdown_time_secs.is_finite(), "{result:?}");
    assert_eq!(has("/world/touchdown", "Points3D:positions"), 1);
    // The flown path grows while it flies: every fifth sample, and once at the end.
    let paths = has("/world/multirotor_path", "LineStrips3D:strips");
    assert!(
        paths >= samples / 5 && paths <= samples / 5 + 2,
        "{paths} paths for {samples} samples"
    );
    assert_eq!(has("/result", "TextDocument:text"), 1);
    assert!(
        has("/events", "TextLog:text") >= 2,
        "landing allowed, outcome"
    );

    // The pad is the 0.5 m square, 1 cm thick, its top face at deck height.
    let half = d.series::<rerun::components::HalfSize3D>("/world/pad", "Boxes3D:half_sizes");
    let h = half[0].1.0.0;
    assert!(
        (h[0] - 0.25).abs() < 1e-6 && (h[1] - 0.25).abs() < 1e-6,
        "{h:?}"
    );
    assert!((h[2] - 0.005).abs() < 1e-6, "{h:?}");
    // Its attitude tilts the normal by the logged tilt at every sample.
    let quats = d.series::<rerun::components::RotationQuat>("/world/pad", "Transform3D:quaternion");
    let tilts = d.series::<rerun::components::Scalar>("/plots/tilt_deg", "Scalars:scalars");
    assert_eq!(quats.len(), tilts.len());
    let mut max_tilt = 0.0f64;
    for ((tq, q), (tt, tilt)) in quats.iter().zip(&tilts) {
        assert!((tq - tt).abs() < 1e-9);
        let [x, y, _, _] = q.0.0.map(f64::from);
        let nz = 1.0 - 2.0 * (x * x + y * y);
        let from_quat = nz.clamp(-1.0, 1.0).acos().to_degrees();
        assert!(
            (from_quat - tilt.0.0).abs() < 0.05,
            "t = {tq}: {from_quat} vs {}",
            tilt.0.0
        );
        max_tilt = max_tilt.max(tilt.0.0);
    }
    assert!(max_tilt > 1.0, "the pad moves: {max_tilt}°");
    // Times span the trial.
    let last = tilts.last().unwrap().0;
    assert!((last - result.sim_duration_secs).abs() < 0.021, "{last}");
    assert!(tilts[0].0 >= 0.0);
    // The phase goes 0 → 1 when landing is allowed.
    let phases = d.series::<rerun::components::Scalar>("/plots/phase", "Scalars:scalars");
    assert!(phases[0].1.0.0.abs() < 1e-12);
    let first_descent = phases.iter().find(|(_, p)| p.0.0 > 0.5).unwrap().0;
    assert!(
        (first_descent - result.landing_allowed_secs).abs() < 0.021,
        "{first_descent} vs {}",
        result.landing_allowed_secs
    );
    // The touchdown point and the result document match the result.
    let td = d.series::<rerun::components::Position3D>("/world/touchdown", "Points3D:positions");
    assert!((td[0].0 - result.touchdown_time_secs).abs() < 1e-6);
    for k in 0..3 {
        assert!((f64::from(td[0].1.0.0[k]) - result.touchdown_world_m[k]).abs() < 1e-5);
    }
    let doc = d.series::<rerun::components::Text>("/result", "TextDocument:text");
    let text = doc[0].1.0.to_string();
    assert!(text.contains("# Trial result"), "{text}");
    assert!(text.contains("| touchdown tilt |"), "{text}");
    assert!(text.contains(&format!("{:?}", result.outcome)), "{text}");

    verify_with_the_rerun_cli(&path);
}

/// `rerun rrd verify FILE` when the pip `rerun` program is installed.
fn verify_with_the_rerun_cli(path: &Path) {
    let version = std::process::Command::new("rerun")
        .arg("--version")
        .output();
    match version {
        Ok(v) if v.status.success() => {
            let out = std::process::Command::new("rerun")
                .args(["rrd", "verify"])
                .arg(path)
                .output()
                .unwrap();
            assert!(
                out.status.success(),
                "rerun rrd verify: {}\n{}",
                String::from_utf8_lossy(&out.stdout),
                String::from_utf8_lossy(&out.stderr)
            );
            eprintln!(
                "rerun rrd verify ({}) passed",
                String::from_utf8_lossy(&v.stdout).trim()
            );
        }
        _ => eprintln!("no `rerun` program on PATH: skipped `rerun rrd verify`"),
    }
}

#[test]
fn run_with_rrd_records_a_timed_out_trial_without_a_touchdown() {
    let path = tmp("short-trial.rrd");
    let _ = std::fs::remove_file(&path);
    let config = tmp("short-trial.toml");
    std::fs::write(&config, "time_limit_secs = 0.5\n").unwrap();
    run(&[config.to_str().unwrap(), "--rrd", path.to_str().unwrap()]).unwrap();
    let d = Decoded::read(&path);
    let rows = d.rows();
    assert!(!rows.contains_key("/world/touchdown"), "{rows:#?}");
    assert_eq!(rows["/result"]["TextDocument:text"], 1);
    assert_eq!(
        rows["/world/pad"]["Transform3D:quaternion"], 26,
        "0..=0.5 s at 50 Hz"
    );
    let doc = d.series::<rerun::components::Text>("/result", "TextDocument:text");
    assert!(doc[0].1.0.to_string().contains("TimedOut"));
    let t = d.series::<rerun::components::Scalar>("/plots/tilt_deg", "Scalars:scalars");
    assert!((t.last().unwrap().0 - 0.5).abs() < 1e-9);
}

#[test]
fn bad_destinations_are_errors_not_panics() {
    let e = run(&["--rrd", "/nonexistent-dir/x.rrd"]).unwrap_err();
    assert!(format!("{e:#}").contains("creating the recording"), "{e:#}");
    let e = run(&["--connect", "ftp://nowhere"]).unwrap_err();
    assert!(format!("{e:#}").contains("rerun gRPC address"), "{e:#}");
}

/// At sea (`configs/sea.toml`) the recording shows the vessel: its hull (the response
/// model's box) and the pad on it move together, heaving, rolling and pitching with the
/// deck as the trial's own samples say (kept as it is recorded, `Traced`).
#[test]
fn a_sea_trial_records_the_vessel_moving_with_its_deck() {
    let path = tmp("sea-trial.rrd");
    let _ = std::fs::remove_file(&path);
    let file = Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/sea.toml");
    let args = dmpc_cli::trial_args::TrialArgs::default();
    let config = dmpc_cli::trial_args::config_of(Some(&file), &args).unwrap();
    let sea = config.sea.clone().unwrap();
    let map = dmpc_cli::run::map_of(&config).unwrap();
    let scene = Scene::of(&config);
    assert!(scene.hull.is_some());
    let mut recorder = record::open(&scene, Some(&path), false, None).unwrap();
    let mut traced = dmpc::sim::Traced::new(recorder.as_observer());
    let result = dmpc::run_trial(&config, &map, &mut traced).unwrap();
    let trace = traced.trace;
    recorder.finish(&result).unwrap();
    drop(recorder);

    let d = Decoded::read(&path);
    let rows = d.rows();
    assert_eq!(rows["/world/sea"]["Boxes3D:half_sizes"], 1);
    // The hull: L × B, from the draft below the water line to the drawn freeboard, and
    // the mast; in the pad's frame, so its centre is z_d below the pad.
    let half = d.series::<rerun::components::HalfSize3D>("/world/carrier", "Boxes3D:half_sizes");
    let centres = d.series::<rerun::components::Translation3D>("/world/carrier", "Boxes3D:centers");
    let h = half[0].1.0.0.map(f64::from);
    let v = &sea.vessel;
    assert!((h[0] - 0.5 * v.length_m).abs() < 1e-6, "{h:?}");
    assert!((h[1] - 0.5 * v.beam_m).abs() < 1e-6, "{h:?}");
    assert!(
        (h[2] - v.draft_m).abs() < 1e-6,
        "draft and an equal freeboard: {h:?}"
    );
    let c = centres[0].1.0.0.map(f64::from);
    assert!((c[2] + config.platform.deck_height_m).abs() < 1e-6, "{c:?}");

    let pad_t =
        d.series::<rerun::components::Translation3D>("/world/pad", "Transform3D:translation");
    let pad_q = d.series::<rerun::components::RotationQuat>("/world/pad", "Transform3D:quaternion");
    let hull_t =
        d.series::<rerun::components::Translation3D>("/world/carrier", "Transform3D:translation");
    let hull_q =
        d.series::<rerun::components::RotationQuat>("/world/carrier", "Transform3D:quaternion");
    let heave = d.series::<rerun::components::Scalar>("/plots/deck_heave_m", "Scalars:scalars");
    let n = trace.samples.len();
    for s in [
        pad_t.len(),
        pad_q.len(),
        hull_t.len(),
        hull_q.len(),
        heave.len(),
    ] {
        assert_eq!(s, n);
    }
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    let (mut max_roll, mut max_pitch) = (0.0f64, 0.0f64);
    for (k, s) in trace.samples.iter().enumerate() {
        assert!((pad_t[k].0 - s.t_secs).abs() < 1e-9);
        let z = f64::from(pad_t[k].1.0.0[2]);
        assert!(
            (z - config.platform.deck_height_m - s.deck_heave_m).abs() < 1e-5,
            "t = {}: pad at {z}, heave {}",
            s.t_secs,
            s.deck_heave_m
        );
        assert!((heave[k].1.0.0 - s.deck_heave_m).abs() < 1e-12);
        assert_eq!(hull_t[k].1, pad_t[k].1, "the hull is rigid with the pad");
        assert_eq!(hull_q[k].1, pad_q[k].1, "the hull is rigid with the pad");
        lo = lo.min(s.deck_heave_m);
        hi = hi.max(s.deck_heave_m);
        max_pitch = max_pitch.max(s.pad[0].abs());
        max_roll = max_roll.max(s.pad[1].abs());
    }
    // H_s 0.2 m: the deck heaves by centimetres and both rolls and pitches.
    assert!(hi - lo > 0.03, "heave range {lo}..{hi}");
    assert!(
        max_pitch.to_degrees() > 0.5 && max_roll.to_degrees() > 0.5,
        "pitch {max_pitch}, roll {max_roll} rad"
    );
}
