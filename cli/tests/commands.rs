//! The `dmpc-cli` binary end to end: `run` (table, JSON, configuration files, errors) and
//! `train-gp` feeding `run --gp`.

#![allow(clippy::unwrap_used)]

use std::process::Command;

fn cli(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_dmpc-cli"))
        .args(args)
        .output()
        .unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn temp(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("dmpc-cli-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

/// The value of a row of `run`'s two-column table.
fn row<'a>(table: &'a str, name: &str) -> &'a str {
    table
        .lines()
        .find_map(|l| {
            l.strip_prefix(name)
                .filter(|rest| rest.starts_with("  "))
                .map(str::trim)
        })
        .unwrap_or_else(|| panic!("no row `{name}` in:\n{table}"))
}

#[test]
fn run_prints_the_outcome_and_json_with_every_metric() {
    let (ok, out, err) = cli(&[
        "run",
        "--wave",
        "calm",
        "--strategy",
        "cooperative",
        "--seed",
        "1",
    ]);
    assert!(ok, "{err}");
    assert_eq!(row(&out, "outcome"), "Success (landed on the pad)", "{out}");
    assert_eq!(row(&out, "strategy"), "cooperative", "{out}");

    // One trial as a table and as JSON: the same numbers, and those consistent with the
    // problem (the default configuration but the platform's start).
    let args = ["run", "--platform-start", "-1", "0"];
    let (ok, table, err) = cli(&args);
    assert!(ok, "{err}");
    let (ok, out, err) = cli(&[&args[..], &["--json"]].concat());
    assert!(ok, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let f = |key: &str| {
        v[key]
            .as_f64()
            .unwrap_or_else(|| panic!("`{key}` is not a number in {v}"))
    };
    assert_eq!(v["platform_start"][0].as_f64(), Some(-1.0));
    assert_eq!(v["strategy"], "proposed");
    assert_eq!(v["outcome"], "success", "{v}");
    assert_eq!(v["success"], true);
    assert_eq!(row(&table, "outcome"), "Success (landed on the pad)");
    let tilt_deg = f("touchdown_tilt_deg");
    let t_td = f("touchdown_time_secs");
    assert_eq!(row(&table, "touchdown tilt"), format!("{tilt_deg:.2}°"));
    assert_eq!(row(&table, "touchdown time"), format!("{t_td:.3} s"));
    assert_eq!(
        row(&table, "touchdown speed rel. pad"),
        format!("{:.3} m/s", f("touchdown_speed_m_s"))
    );
    assert_eq!(v["aborts"], 0);
    assert_eq!(row(&table, "descents aborted"), "0");
    // Within the touchdown limits (MODEL.md §8) and on the pad's footprint.
    let c = dmpc::TrialConfig::default();
    let speed = f("touchdown_speed_m_s");
    assert!(speed > 0.0 && speed <= c.touchdown.max_speed_m_s, "{speed}");
    assert!(
        tilt_deg.to_radians().tan() <= c.touchdown.friction,
        "{tilt_deg}"
    );
    for i in 0..2 {
        let x = v["touchdown_pad_m"][i].as_f64().unwrap();
        assert!(x.abs() <= 0.5 * c.pad.side_m, "{v}");
    }
    // In order: landing allowed, then touchdown, which ends the trial.
    let allowed = f("landing_allowed_secs");
    assert!(0.0 < allowed && allowed < t_td, "{allowed} {t_td}");
    assert!((f("sim_duration_secs") - t_td).abs() < 1e-12, "{v}");
    // Counts: one multirotor solve (and message to the platform) every dt_m from t = 0,
    // one platform solve (and message back) every dt_p from its start offset, before the
    // touchdown.
    let (dt_m, dt_p) = (c.multirotor.mpc.dt_secs, c.platform.mpc.dt_secs);
    let n_m = (t_td / dt_m).ceil() as u64;
    let n_p = ((t_td - c.platform.mpc.start_offset_secs) / dt_p).floor() as u64 + 1;
    assert_eq!(v["multirotor_solves"]["count"].as_u64(), Some(n_m), "{v}");
    assert_eq!(v["platform_solves"]["count"].as_u64(), Some(n_p), "{v}");
    assert_eq!(v["messages_to_platform"]["sent"].as_u64(), Some(n_m), "{v}");
    assert_eq!(
        v["messages_to_multirotor"]["sent"].as_u64(),
        Some(n_p),
        "{v}"
    );
    for (key, name, n) in [
        ("messages_to_platform", "messages to platform", n_m),
        ("messages_to_multirotor", "messages to multirotor", n_p),
    ] {
        let dropped = v[key]["dropped"].as_u64().unwrap();
        assert_eq!(dropped, 0, "{v}");
        assert_eq!(row(&table, name), format!("{n} sent, 0 dropped"));
    }
    assert!(
        row(&table, "multirotor solves").starts_with(&format!("{n_m} (")),
        "{table}"
    );
    assert!(
        row(&table, "platform solves").starts_with(&format!("{n_p} (")),
        "{table}"
    );
    for key in [
        "touchdown_world_m",
        "mean_linear_energy_j",
        "mean_rotational_energy_j",
    ] {
        assert!(v.get(key).is_some(), "missing {key}");
    }
}

#[test]
fn configuration_files_round_trip_and_bad_keys_are_named() {
    let (ok, printed, _) = cli(&["run", "--print-config", "--seed", "9"]);
    assert!(ok);
    let path = temp("printed.toml");
    std::fs::write(&path, &printed).unwrap();
    let (ok, again, err) = cli(&["run", path.to_str().unwrap(), "--print-config"]);
    assert!(ok, "{err}");
    assert_eq!(printed, again);
    assert!(printed.contains("seed = 9"));

    let bad = temp("bad.toml");
    std::fs::write(&bad, "[platform]\nstrat = [0.0, 0.0, 0.0]\n").unwrap();
    let (ok, _, err) = cli(&["run", bad.to_str().unwrap()]);
    assert!(!ok);
    assert!(
        err.contains("strat") && err.contains("deck_height_m"),
        "{err}"
    );
    let (ok, _, err) = cli(&["run", "--platform-start", "4", "0"]);
    assert!(!ok && err.contains("platform.start"), "{err}");
    let (ok, _, err) = cli(&["run", "/nonexistent/x.toml"]);
    assert!(!ok && err.contains("/nonexistent/x.toml"), "{err}");
    // Every shipped configuration parses.
    for entry in std::fs::read_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/../configs")).unwrap() {
        let p = entry.unwrap().path();
        let (ok, _, err) = cli(&["run", p.to_str().unwrap(), "--print-config"]);
        assert!(ok, "{}: {err}", p.display());
    }
}

#[test]
fn train_gp_writes_a_model_that_run_flies_on() {
    let model = temp("tilt-gp.json");
    let (ok, out, err) = cli(&[
        "train-gp",
        "--out",
        model.to_str().unwrap(),
        "--restarts",
        "2",
    ]);
    assert!(ok, "{err}");
    assert!(
        out.contains("log marginal likelihood") && out.contains("held-out RMSE"),
        "{out}"
    );
    let (ok, out, err) = cli(&[
        "run",
        "--strategy",
        "gp-mean",
        "--gp",
        model.to_str().unwrap(),
        "--json",
    ]);
    assert!(ok, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["strategy"], "gp-mean");
    // The goal stayed inside the data box [−0.5, 0.5]² (plus ε_p).
    let x = v["touchdown_world_m"][0].as_f64().unwrap();
    assert!(x.abs() < 0.56, "{x}");
    // A corrupt model file is an error naming the file.
    let bad = temp("bad-gp.json");
    std::fs::write(&bad, "{\"version\": 1, \"kernel\": 3}").unwrap();
    let (ok, _, err) = cli(&[
        "run",
        "--strategy",
        "gp-mean",
        "--gp",
        bad.to_str().unwrap(),
    ]);
    assert!(!ok && err.contains("bad-gp.json"), "{err}");
    // Recorded samples from CSV; a bad row names its line.
    let csv = temp("samples.csv");
    let mut text = String::from("qx,qy,t_wave,tilt_deg\n");
    for i in 0..30 {
        let (qx, t) = (-0.5 + i as f64 / 29.0, 0.07 * i as f64);
        let tilt = 8.0 * (qx + 3.5) * (std::f64::consts::PI * (5.0 + t + qx)).sin();
        text.push_str(&format!("{qx},0.1,{t},{tilt}\n"));
    }
    std::fs::write(&csv, &text).unwrap();
    let (ok, out, err) = cli(&[
        "train-gp",
        "--csv",
        csv.to_str().unwrap(),
        "--out",
        model.to_str().unwrap(),
        "--restarts",
        "1",
    ]);
    assert!(ok, "{err}");
    assert!(out.contains("30 samples"), "{out}");
    text.push_str("0.1,0.2,x,3\n");
    std::fs::write(&csv, &text).unwrap();
    let (ok, _, err) = cli(&[
        "train-gp",
        "--csv",
        csv.to_str().unwrap(),
        "--out",
        model.to_str().unwrap(),
    ]);
    assert!(!ok && err.contains("line 32"), "{err}");
}

#[test]
fn an_experiment_writes_every_file_and_resumes() {
    let out = temp("exp3");
    let _ = std::fs::remove_dir_all(&out);
    let (ok, stdout, err) = cli(&[
        "experiment",
        "exp3",
        "--out",
        out.to_str().unwrap(),
        "--trials",
        "1",
        "--quiet",
    ]);
    assert!(ok, "{err}");
    // Both presets by default, paired: 9 trials each.
    assert!(stdout.contains("18 trials run"), "{stdout}");
    for f in [
        "exp3-trials.csv",
        "exp3-summary.json",
        "exp3-summary.md",
        "exp3-testbed-summary.json",
        "exp3-testbed-tilt-boxplot.png",
        "exp3-testbed-timeseries.svg",
        "REPORT.md",
        "exp3-tilt-boxplot.png",
        "exp3-tilt-boxplot.svg",
        "exp3-landing-xy.png",
        "exp3-pad-points.svg",
        "exp3-energy.png",
        "exp3-timeseries.png",
    ] {
        assert!(out.join(f).exists(), "{f}");
    }
    assert_eq!(std::fs::read_dir(out.join("trials")).unwrap().count(), 18);
    let report = std::fs::read_to_string(out.join("REPORT.md")).unwrap();
    assert!(report.contains("**The paper:**") && report.contains("exp3-tilt-boxplot.png"));
    assert!(report.contains("```toml"), "the configuration used");
    assert!(
        report.contains("**Where the ideal simulator differs from the paper, and why:**")
            && report.contains("against the paper's 23-32 %"),
        "the differences from the paper, quantified"
    );
    assert!(
        report.contains("| claim | paper | ideal | testbed |"),
        "{report}"
    );
    assert!(
        report.contains("**Claim by claim, under the testbed:**"),
        "{report}"
    );
    // A PNG starts with its signature; the SVG has text drawn with the shipped font.
    let png = std::fs::read(out.join("exp3-tilt-boxplot.png")).unwrap();
    assert_eq!(&png[..4], b"\x89PNG");
    let svg = std::fs::read_to_string(out.join("exp3-tilt-boxplot.svg")).unwrap();
    assert!(svg.contains("touchdown tilt"));
    let csv = std::fs::read_to_string(out.join("exp3-trials.csv")).unwrap();
    assert_eq!(csv.lines().count(), 19, "header and 18 rows");
    // Resume: a finished trial is not rerun; a deleted one is.
    std::fs::remove_file(out.join("trials/exp3-gp-mean-s1-t0.json")).unwrap();
    let (ok, stdout, err) = cli(&[
        "experiment",
        "exp3",
        "--out",
        out.to_str().unwrap(),
        "--trials",
        "1",
        "--quiet",
    ]);
    assert!(ok, "{err}");
    assert!(
        stdout.contains("1 trials run") && stdout.contains("17 already done"),
        "{stdout}"
    );
    let again = std::fs::read_to_string(out.join("exp3-trials.csv")).unwrap();
    // The rerun trial is the same trial (seeded): identical rows but for wall-clock times.
    let strip = |s: &str| -> Vec<String> {
        s.lines()
            .map(|l| {
                l.split(',')
                    .enumerate()
                    .filter(|(i, _)| ![22, 23, 25, 26].contains(i))
                    .map(|(_, f)| f.to_owned())
                    .collect::<Vec<_>>()
                    .join(",")
            })
            .collect()
    };
    assert_eq!(strip(&csv), strip(&again));
    let (ok, _, err) = cli(&["experiment", "exp9", "--out", out.to_str().unwrap()]);
    assert!(!ok && err.contains("exp9"), "{err}");
}

#[test]
fn a_sweep_writes_its_figures_and_the_report_keeps_earlier_experiments() {
    let out = temp("sweep");
    let _ = std::fs::remove_dir_all(&out);
    let dir = out.to_str().unwrap();
    let quick = [
        "--trials",
        "1",
        "--starts",
        "1",
        "--quiet",
        "--realism",
        "ideal",
    ];
    let (ok, stdout, err) = cli(&[&["experiment", "exp1", "--out", dir], &quick[..]].concat());
    assert!(ok, "{err}");
    assert!(stdout.contains("4 trials run"), "{stdout}");
    let (ok, stdout, err) = cli(&[&["experiment", "waves", "--out", dir], &quick[..]].concat());
    assert!(ok, "{err}");
    assert!(
        stdout.contains("32 trials run"),
        "4 strategies × 8 amplitudes: {stdout}"
    );
    for f in [
        "waves-trials.csv",
        "waves-summary.json",
        "waves-summary.md",
        "waves-amplitude.png",
        "waves-amplitude.svg",
    ] {
        assert!(out.join(f).exists(), "{f}");
    }
    let cells: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("waves-summary.json")).unwrap())
            .unwrap();
    let cells = cells.as_array().unwrap();
    assert_eq!(cells.len(), 4 * 8, "one cell per strategy and amplitude");
    // On a still deck (A = 0, condition 0) every strategy lands flat.
    for c in cells.iter().filter(|c| c["point"] == 0) {
        assert_eq!(c["successes"], 1, "{c}");
        assert_eq!(c["tilt_median_deg"], 0.0, "{c}");
    }
    let csv = std::fs::read_to_string(out.join("waves-trials.csv")).unwrap();
    assert_eq!(csv.lines().count(), 33);
    assert!(
        csv.lines().nth(1).unwrap().ends_with(",A = 0 °/m,0,ideal"),
        "{csv}"
    );
    let svg = std::fs::read_to_string(out.join("waves-amplitude.svg")).unwrap();
    assert!(svg.contains("wave amplitude A"));
    let report = std::fs::read_to_string(out.join("REPORT.md")).unwrap();
    assert!(
        report.contains("## exp1") && report.contains("## waves"),
        "both experiments"
    );
    assert!(report.contains("**What the sweep shows:**") && report.contains("waves-amplitude.png"));
    assert!(
        report.contains("proposed, wave amplitude A: success 100 % at A = 0 °/m"),
        "{report}"
    );
    let (ok, _, err) = cli(&[
        &["experiment", "comms", "--out", dir, "--starts", "0"],
        &quick[..2],
    ]
    .concat());
    assert!(!ok && err.contains("--starts"), "{err}");
}

#[test]
fn export_ocp_then_solve_prints_and_writes_the_solution() {
    let file = temp("platform-instance.json");
    let f = file.to_str().unwrap();
    let (ok, _, err) = cli(&[
        "export-ocp",
        "--agent",
        "platform",
        "--strategy",
        "proposed",
        "--at",
        "0.5",
        "-o",
        f,
    ]);
    assert!(ok, "{err}");
    let inst: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&file).unwrap()).unwrap();
    assert_eq!(inst["agent"], "platform");
    assert_eq!(inst["version"], 1);
    assert_eq!(inst["map"]["type"], "oracle");
    let t0 = inst["t0_secs"].as_f64().unwrap();
    assert!((0.5..0.61).contains(&t0), "{t0}");
    assert_eq!(
        inst["initial_guess"]["states"].as_array().unwrap().len(),
        21
    );

    let (ok, out, err) = cli(&["solve", f]);
    assert!(ok, "{err}");
    assert!(
        out.contains("Converged") && out.contains("objective"),
        "{out}"
    );
    let (ok, out, err) = cli(&["solve", f, "--json"]);
    assert!(ok, "{err}");
    let conv: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(conv["status"], "Converged");
    assert!(conv["kkt_residual"].as_f64().unwrap() <= 1e-8);
    assert_eq!(conv["states"].as_array().unwrap().len(), 21);
    assert_eq!(conv["inputs"].as_array().unwrap().len(), 20);
    assert_eq!(conv["n_variables"], 105);
    let (ok, out, err) = cli(&["solve", f, "--mode", "rti", "--json"]);
    assert!(ok, "{err}");
    let rti: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(rti["iterations"], 1);
    // One RTI step from the warm start gets close to the optimum, not to it exactly (its
    // point need not be feasible, so its objective may be on either side).
    let (jc, jr) = (
        conv["objective"].as_f64().unwrap(),
        rti["objective"].as_f64().unwrap(),
    );
    assert!(
        (jr - jc).abs() > 1e-12 * jc.abs() && (jr - jc).abs() < 1e-3 * jc.abs(),
        "{jc} {jr}"
    );

    // A batch into a directory.
    let dir = temp("instances");
    let (ok, out, err) = cli(&[
        "export-ocp",
        "--agent",
        "multirotor",
        "--every",
        "0.5",
        "--until",
        "1.0",
        "-o",
        dir.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    assert_eq!(out.lines().count(), 3, "{out}");

    // A bad file: the error names the field.
    let mut bad = inst.clone();
    bad["platform"]["goal_lb"][0] = 2.0.into();
    let bad_file = temp("bad-instance.json");
    std::fs::write(&bad_file, bad.to_string()).unwrap();
    let (ok, _, err) = cli(&["solve", bad_file.to_str().unwrap()]);
    assert!(!ok);
    assert!(err.contains("platform.goal_lb[0]"), "{err}");
}

fn strs(v: &[String]) -> Vec<&str> {
    v.iter().map(String::as_str).collect()
}

/// Sizes that would exhaust memory, hang or write a t = 0 instance silently are errors
/// before anything is allocated or run: the command fails with its error alone (nothing on
/// stdout) and writes no output.
#[test]
fn sizes_that_would_hang_or_exhaust_memory_are_errors_up_front() {
    let out = temp("sizes");
    let o = out.to_str().unwrap();
    let model = temp("sizes-model.json");
    let m = model.to_str().unwrap();
    let fails = |args: &[&str], needles: &[&str]| {
        let (ok, stdout, err) = cli(args);
        assert!(!ok, "{args:?} succeeded: {stdout}");
        for n in needles {
            assert!(err.contains(n), "{args:?}: `{n}` not in: {err}");
        }
        assert!(!err.contains("panicked"), "{args:?}: {err}");
        assert!(err.starts_with("error: "), "{args:?}: {err}");
        assert!(stdout.is_empty(), "{args:?} ran: {stdout}");
        assert!(!out.exists(), "{args:?} wrote {}", out.display());
    };
    // train-gp: 10⁶ synthetic points need an 8 TB covariance matrix.
    fails(
        &["train-gp", "--out", m, "--points", "1000000"],
        &["--points", "1000000 points", "8.0 TB", "2000"],
    );
    // A CSV of 2001 rows: refused, with what to do instead; --subsample fits a subset.
    let csv = temp("sizes-rows.csv");
    let mut text = String::from("qx,qy,t_wave,tilt_deg\n");
    for i in 0..2001 {
        let (qx, t) = ((i % 37) as f64 / 36.0 - 0.5, (i % 101) as f64 * 0.0199);
        let wave = 8.0 * (qx + 3.5) * (std::f64::consts::PI * (5.0 + t + qx)).sin();
        text.push_str(&format!(
            "{qx},{},{t},{wave}\n",
            (i % 13) as f64 / 12.0 - 0.5
        ));
    }
    std::fs::write(&csv, text).unwrap();
    let c = csv.to_str().unwrap();
    fails(
        &["train-gp", "--out", m, "--csv", c],
        &["2001 points", "32.0 MB", "--subsample"],
    );
    fails(
        &["train-gp", "--out", m, "--csv", c, "--subsample", "2500"],
        &["--subsample", "2500 points"],
    );
    assert!(!model.exists(), "a refused fit wrote {m}");
    let (ok, stdout, err) = cli(&[
        "train-gp",
        "--out",
        m,
        "--csv",
        c,
        "--subsample",
        "60",
        "--restarts",
        "1",
    ]);
    assert!(ok, "{err}");
    assert!(stdout.contains("fitted a GP to 60 samples"), "{stdout}");
    assert!(
        err.contains("fitting an exact GP to 60 samples: 2 starts"),
        "{err}"
    );
    assert!(stdout.contains("likelihood evaluations in"), "{stdout}");
    let saved: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&model).unwrap()).unwrap();
    assert_eq!(saved["targets"].as_array().unwrap().len(), 60);
    // export-ocp: windows that are empty, not numbers, negative, too fine or too long.
    let export = |extra: &[&'static str]| -> Vec<String> {
        ["export-ocp", "-o", o]
            .iter()
            .chain(extra)
            .map(|s| (*s).to_owned())
            .collect()
    };
    fails(
        &strs(&export(&["--every", "1e-9"])),
        &["--every 0.000000001", "instances"],
    );
    fails(
        &strs(&export(&["--every", "1", "--until", "1e9"])),
        &["--until 1000000000", "time limit"],
    );
    fails(
        &strs(&export(&["--every", "1", "--from", "5", "--until", "2"])),
        &["empty"],
    );
    fails(
        &strs(&export(&["--every", "1", "--from", "nan"])),
        &["--from NaN"],
    );
    fails(
        &strs(&export(&["--every", "1", "--until", "-3"])),
        &["--until -3"],
    );
    fails(&strs(&export(&["--from", "1"])), &["--every"]);
    fails(&strs(&export(&["--at", "-1"])), &["--at -1"]);
    // experiment: counts that abort on allocation or start thousands of threads.
    fails(
        &["experiment", "exp1", "--out", o, "--trials", "4000000000"],
        &["--trials 4000000000", "1..=10000"],
    );
    fails(
        &["experiment", "exp1", "--out", o, "--jobs", "10000"],
        &["--jobs 10000", "1..=256"],
    );
}

/// A solve that ends in `NumericalFailure` exits non-zero and does not report a KKT
/// residual of 0.
#[test]
fn a_failed_solve_exits_non_zero_with_the_residual_it_had() {
    let file = temp("failing-instance.json");
    let f = file.to_str().unwrap();
    let (ok, _, err) = cli(&["export-ocp", "--agent", "multirotor", "-o", f]);
    assert!(ok, "{err}");
    let mut inst: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&file).unwrap()).unwrap();
    // A finite initial guess whose cost overflows: (1e200)² is +∞, so the first
    // linearisation fails.
    inst["initial_guess"]["states"][5][0] = 1e200.into();
    std::fs::write(&file, inst.to_string()).unwrap();
    for json in [false, true] {
        let args: &[&str] = if json {
            &["solve", f, "--json"]
        } else {
            &["solve", f]
        };
        let (ok, out, err) = cli(args);
        assert!(!ok, "a failed solve exited 0: {out}");
        assert!(err.contains("NumericalFailure"), "{err}");
        assert!(err.contains("KKT residual NaN"), "{err}");
        assert!(!out.contains("KKT residual       0.000e0"), "{out}");
        if json {
            let r: serde_json::Value = serde_json::from_str(&out).unwrap();
            assert_eq!(r["status"], "NumericalFailure");
            assert!(r["kkt_residual"].is_null(), "{r}"); // NaN has no JSON spelling
        }
    }
}

/// A standard problem (format version 2) through the same `solve` and `peer`:
/// the pendulum's stabilisation to IPOPT's objective, the peer's summary by problem and N.
#[test]
fn solve_and_peer_take_standard_problems() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../benches/peer");
    let file = root.join("standard/pendulum-stabilise-n20.json");
    let (ok, out, err) = cli(&["solve", file.to_str().unwrap(), "--json"]);
    assert!(ok, "{err}");
    let r: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(r["status"], "Converged");
    assert_eq!(r["problem"], "pendulum on a cart");
    assert_eq!(r["n_variables"], 104);
    let fixture: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(root.join("ipopt-results-standard.json")).unwrap(),
    )
    .unwrap();
    let j_ipopt = fixture["instances"]["pendulum-stabilise-n20.json"]["objective"]
        .as_f64()
        .unwrap();
    let j = r["objective"].as_f64().unwrap();
    assert!((j - j_ipopt).abs() < 1e-6 * j_ipopt.abs(), "{j} {j_ipopt}");

    let chain = root.join("standard/chain-m3-n20.json");
    let (ok, out, err) = cli(&[
        "peer",
        file.to_str().unwrap(),
        chain.to_str().unwrap(),
        "--ipopt",
        root.join("ipopt-results-standard.json").to_str().unwrap(),
        "--repeat",
        "1",
    ]);
    assert!(ok, "{err}");
    assert!(out.contains("| pendulum on a cart | 20 | 1 |"), "{out}");
    assert!(out.contains("| hanging chain M = 3 | 20 | 1 |"), "{out}");
    assert!(out.contains("over 2 instances"), "{out}");
}

/// `run --deck-csv FILE` writes the deck motion a sea trial met, and the pad plays it
/// from the trial's start (`pad wave --record FILE --from H`, on the emulator); without a
/// `[sea]` table there is no deck to record, and the error says so.
#[test]
fn a_sea_trial_s_deck_is_written_and_the_pad_plays_it() {
    let csv = temp("sea-deck.csv");
    let sea = concat!(env!("CARGO_MANIFEST_DIR"), "/../configs/sea.toml");
    let (ok, out, err) = cli(&["run", sea, "--deck-csv", csv.to_str().unwrap()]);
    assert!(ok, "{err}");
    assert!(out.contains("outcome"), "{out}");
    assert!(err.contains("the trial starts 60 s into it"), "{err}");
    let record = dmpc::sea::DeckRecord::load(&csv).unwrap();
    let [t0, t1] = record.span_secs();
    assert!(t0 == 0.0 && t1 > 60.5, "{t0} {t1}");
    let (ok, out, err) = cli(&[
        "pad",
        "--emulator",
        "wave",
        "--record",
        csv.to_str().unwrap(),
        "--from",
        "60",
        "--duration",
        "0.5",
    ]);
    assert!(ok, "{err}");
    assert!(format!("{out}{err}").contains("heave"), "{out}{err}");
    let (ok, _, err) = cli(&["run", "--deck-csv", csv.to_str().unwrap()]);
    assert!(!ok);
    assert!(
        err.contains("--deck-csv") && err.contains("no [sea] table"),
        "{err}"
    );
    let (ok, _, err) = cli(&["run", sea, "--deck-csv", "/nonexistent-dir/deck.csv"]);
    assert!(!ok);
    assert!(
        err.contains("--deck-csv /nonexistent-dir/deck.csv: writing it"),
        "{err}"
    );
}
