//! `dmpc-cli experiment`'s output directory as a store: a resume under
//! another configuration, a second process on the same directory, a record under another
//! trial's name; and the tables of a quick look (`--starts 1`).

#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};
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

/// A fresh directory for one test.
fn fresh(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("dmpc-integrity-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// `experiment exp2` at one start, one trial per strategy (4 trials), into `dir`, in the
/// ideal simulator.
fn exp2(dir: &Path, extra: &[&str]) -> (bool, String, String) {
    let d = dir.to_str().unwrap();
    let quick = [
        "--trials",
        "1",
        "--starts",
        "1",
        "--quiet",
        "--realism",
        "ideal",
    ];
    cli(&[&["experiment", "exp2", "--out", d], &quick[..], extra].concat())
}

fn files_in(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

#[test]
fn a_resume_under_another_configuration_is_an_error_naming_the_difference() {
    let out = fresh("config");
    let (ok, stdout, err) = exp2(&out, &[]);
    assert!(ok, "{err}");
    assert!(stdout.contains("4 trials run"), "{stdout}");
    // A quick look has rows only for the start that ran: strategy × (start 0, all).
    let table = std::fs::read_to_string(out.join("exp2-summary.md")).unwrap();
    assert!(!table.contains("NaN"), "{table}");
    assert_eq!(
        table.lines().filter(|l| l.starts_with("| ")).count(),
        2 + 4 * 2
    );
    assert_eq!(
        json(&out.join("exp2-summary.json"))
            .as_array()
            .unwrap()
            .len(),
        8
    );
    let report = std::fs::read_to_string(out.join("REPORT.md")).unwrap();
    assert!(!report.contains("NaN"), "{report}");

    let drop1 = out.join("drop1.toml");
    std::fs::write(&drop1, "[channel]\ndrop_probability = 1.0\n").unwrap();
    let config = ["--config", drop1.to_str().unwrap()];
    let (ok, stdout, err) = exp2(&out, &config);
    assert!(
        !ok,
        "resumed old results under a new configuration: {stdout}"
    );
    assert!(
        err.contains("another configuration")
            && err.contains("channel.drop_probability = 1.0 against 0.0")
            && err.contains("--force-rerun"),
        "{err}"
    );
    // Nothing was rerun or rewritten.
    let record = json(&out.join("trials/exp2-proposed-s0-t0.json"));
    assert_eq!(record["result"]["messages_to_platform"]["dropped"], 0);

    // --force-rerun: every trial reruns under the new configuration, which the report states.
    let (ok, stdout, err) = exp2(&out, &[&config[..], &["--force-rerun"]].concat());
    assert!(ok, "{err}");
    assert!(
        stdout.contains("4 trials run") && stdout.contains("0 already done"),
        "{stdout}"
    );
    let record = json(&out.join("trials/exp2-proposed-s0-t0.json"));
    let m = &record["result"]["messages_to_platform"];
    assert!(m["sent"].as_u64().unwrap() > 0, "{m}");
    assert_eq!(m["sent"], m["dropped"], "every goal message dropped");
    let manifest = json(&out.join("manifest.json"));
    assert_eq!(record["fingerprint"], manifest["fingerprint"]);
    let report = std::fs::read_to_string(out.join("REPORT.md")).unwrap();
    assert!(report.contains("drop_probability = 1.0"), "{report}");
    // The same configuration again resumes: nothing reruns.
    let (ok, stdout, err) = exp2(&out, &config);
    assert!(
        ok && stdout.contains("0 trials run") && stdout.contains("(4 already done)"),
        "{stdout}{err}"
    );
}

#[test]
fn a_second_experiment_on_a_locked_directory_is_refused_by_name() {
    let out = fresh("lock");
    // Another process holds the directory: here, this test, through the same lock file.
    let mut lock = std::fs::File::create(out.join(".lock")).unwrap();
    lock.lock().unwrap();
    std::io::Write::write_all(&mut lock, b"4242\n").unwrap();
    let (ok, stdout, err) = exp2(&out, &[]);
    assert!(!ok, "ran beside another process: {stdout}");
    assert!(
        err.contains("in use by process 4242") && err.contains(".lock"),
        "{err}"
    );
    assert!(!out.join("trials").exists() || files_in(&out.join("trials")).is_empty());
    // Released (as when that process ends, crashed or not): the lock file left behind
    // does not keep the next run out.
    drop(lock);
    let (ok, stdout, err) = exp2(&out, &[]);
    assert!(ok && stdout.contains("4 trials run"), "{err}");
    assert_eq!(
        files_in(&out.join("trials")),
        [
            "exp2-cooperative-s0-t0.json",
            "exp2-proposed-s0-t0.json",
            "exp2-uav-tilt-s0-t0.json",
            "exp2-usv-tilt-s0-t0.json"
        ],
        "no temporary files left"
    );
}

#[test]
fn two_experiments_started_together_on_one_directory_never_both_run() {
    let out = fresh("race");
    let d = out.to_str().unwrap().to_owned();
    let spawn = || {
        Command::new(env!("CARGO_BIN_EXE_dmpc-cli"))
            .args(["experiment", "exp2", "--out", &d, "--trials", "1"])
            .args(["--starts", "1", "--quiet", "--realism", "ideal"])
            .output()
            .unwrap()
    };
    let (a, b) = std::thread::scope(|s| {
        let a = s.spawn(spawn);
        let b = s.spawn(spawn);
        (a.join().unwrap(), b.join().unwrap())
    });
    let text = |o: &std::process::Output| {
        String::from_utf8_lossy(&o.stdout).into_owned() + &String::from_utf8_lossy(&o.stderr)
    };
    let (ta, tb) = (text(&a), text(&b));
    // Either one ran and the other was refused while it held the directory (named by pid,
    // or as "another process" if it had not yet written its pid), or they ran
    // one after the other (the second resumed): never both ran every trial.
    let ran = |t: &str| t.contains("4 trials run");
    assert!(!(ran(&ta) && ran(&tb)), "{ta}\n{tb}");
    assert!(ran(&ta) || ran(&tb), "{ta}\n{tb}");
    for (o, t) in [(&a, &ta), (&b, &tb)] {
        assert!(o.status.success() || t.contains(" is in use by "), "{t}");
    }
    assert!(out.join("REPORT.md").exists());
    assert_eq!(
        files_in(&out.join("trials")).len(),
        4,
        "no temporary files left"
    );
}

#[test]
fn a_record_under_another_trials_name_is_not_counted_and_reruns() {
    let out = fresh("renamed");
    let (ok, _, err) = exp2(&out, &[]);
    assert!(ok, "{err}");
    let trials = out.join("trials");
    std::fs::copy(
        trials.join("exp2-cooperative-s0-t0.json"),
        trials.join("exp2-proposed-s0-t0.json"),
    )
    .unwrap();
    let (ok, stdout, err) = exp2(&out, &[]);
    assert!(ok, "{err}");
    assert!(
        err.contains("exp2-proposed-s0-t0.json: holds trial exp2-cooperative-s0-t0"),
        "{err}"
    );
    assert!(
        stdout.contains("1 trials run") && stdout.contains("3 already done"),
        "{stdout}"
    );
    // The file now holds its own trial, and the table counts each strategy once.
    let record = json(&trials.join("exp2-proposed-s0-t0.json"));
    assert_eq!(record["key"]["strategy"], "proposed");
    let csv = std::fs::read_to_string(out.join("exp2-trials.csv")).unwrap();
    for s in ["cooperative", "uav-tilt", "usv-tilt", "proposed"] {
        let n = csv
            .lines()
            .filter(|l| l.split(',').nth(2) == Some(s))
            .count();
        assert_eq!(n, 1, "{s}: {csv}");
    }
}
