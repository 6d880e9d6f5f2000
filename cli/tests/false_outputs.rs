//! Output that would say what did not happen: a sweep whose conditions the base
//! configuration overrides, a deck record that runs out, instance files that overwrite each
//! other or requested times dropped without a word, array elements dropped, a trial that
//! overwrites its own configuration, and flags or tables the program would ignore. Each is
//! refused (exit 1 or 2) naming the flag or key, or, where the flag is merely redundant,
//! warned about by name; and the messages of those paths say the right thing.

#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::process::Command;

struct Out {
    code: Option<i32>,
    stdout: String,
    stderr: String,
}

fn cli_in(dir: &Path, args: &[&str]) -> Out {
    let exe =
        std::env::var("DMPC_CLI_EXE").unwrap_or_else(|_| env!("CARGO_BIN_EXE_dmpc-cli").into());
    let out = Command::new(exe)
        .args(args)
        .current_dir(dir)
        .output()
        .unwrap();
    Out {
        code: out.status.code(),
        stdout: String::from_utf8_lossy(&out.stdout).into_owned(),
        stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
    }
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("dmpc-false-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Asserts a refusal (exit 1 or 2, no panic) whose message holds every one of `want`.
fn refused(out: &Out, want: &[&str]) {
    assert!(
        matches!(out.code, Some(1 | 2)),
        "exit {:?}; stdout {}; stderr {}",
        out.code,
        out.stdout,
        out.stderr
    );
    assert!(!out.stderr.contains("panicked"), "{}", out.stderr);
    for w in want {
        assert!(out.stderr.contains(w), "lacks `{w}`: {}", out.stderr);
    }
}

/// A deck record of `rows` rows 0.02 s apart (a 2 s roll of 3°).
fn record_csv(rows: usize) -> String {
    let mut text = String::from("time_s,roll_deg,pitch_deg,heave_m\n");
    for k in 0..rows {
        let t = k as f64 * 0.02;
        text.push_str(&format!(
            "{t},{},0,0\n",
            3.0 * (std::f64::consts::PI * t).sin()
        ));
    }
    text
}

#[test]
fn a_sweep_refuses_a_base_sea_that_would_replace_its_conditions() {
    let dir = scratch("sweep-sea");
    std::fs::write(
        dir.join("sea.toml"),
        "[sea.state]\nsignificant_height_m = 0.2\n",
    )
    .unwrap();
    std::fs::write(dir.join("deck.csv"), record_csv(3000)).unwrap();
    std::fs::write(
        dir.join("record.toml"),
        "[sea]\nrecord = \"deck.csv\"\nrecord_start_secs = 0.0\n",
    )
    .unwrap();
    for (which, wave) in [
        ("waves", "A = 0 °/m, A = 1 °/m, A = 2.3 °/m"),
        ("exp1", "A = 2.3 °/m"),
        ("comms", "A = 8 °/m"),
    ] {
        let out = cli_in(
            &dir,
            &[
                "experiment",
                which,
                "--config",
                "sea.toml",
                "--out",
                "d",
                "--quiet",
            ],
        );
        refused(
            &out,
            &[
                &format!("experiment {which}: the configuration sea.toml has a [sea] table"),
                wave,
                "remove [sea], or run `experiment sea`",
            ],
        );
    }
    let out = cli_in(
        &dir,
        &[
            "experiment",
            "sea",
            "--config",
            "record.toml",
            "--out",
            "d",
            "--quiet",
        ],
    );
    refused(
        &out,
        &[
            "experiment sea: the configuration record.toml sets sea.record = deck.csv",
            "every significant height H_s",
        ],
    );
    assert!(!dir.join("d").join("REPORT.md").exists());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_deck_record_too_short_or_started_past_its_end_is_refused_by_run() {
    let dir = scratch("short-record");
    // Two rows, one second: the trial's 30 s would hold the last row for 29 s.
    std::fs::write(dir.join("two.csv"), record_csv(2)).unwrap();
    std::fs::write(dir.join("long.csv"), record_csv(1001)).unwrap();
    let write = |name: &str, text: &str| std::fs::write(dir.join(name), text).unwrap();
    write(
        "two.toml",
        "[wave]\nrandom_phase = false\n[sea]\nrecord = \"two.csv\"\n",
    );
    write(
        "past.toml",
        "[wave]\nrandom_phase = false\n[sea]\nrecord = \"long.csv\"\nrecord_start_secs = 25.0\n",
    );
    refused(
        &cli_in(&dir, &["run", "two.toml"]),
        &[
            "sea.record two.csv: the record is 0.020 s long (2 rows)",
            "time_limit_secs 30 s",
            "Set time_limit_secs to at most 0.020",
        ],
    );
    refused(
        &cli_in(&dir, &["run", "past.toml"]),
        &[
            "sea.record long.csv: the trial starts 25.000 s after its first row",
            "at or after its end: the record is 20.000 s long (1001 rows)",
        ],
    );
    // The strategies that learn from the deck before the trial need that history.
    refused(
        &cli_in(&dir, &["run", "past.toml", "--strategy", "predictor"]),
        &["sea.record long.csv"],
    );
    // The simulator refuses what `pad wave --record --from` refuses.
    let pad = cli_in(
        &dir,
        &[
            "pad",
            "--emulator",
            "wave",
            "--record",
            "long.csv",
            "--from",
            "25",
        ],
    );
    refused(&pad, &["--from 25"]);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_sea_record_beside_a_sea_state_is_refused_naming_the_key() {
    let dir = scratch("record-state");
    std::fs::write(dir.join("deck.csv"), record_csv(3000)).unwrap();
    std::fs::write(
        dir.join("c.toml"),
        "[sea]\nrecord = \"deck.csv\"\n[sea.state]\nsignificant_height_m = 0.3\n",
    )
    .unwrap();
    refused(
        &cli_in(&dir, &["run", "c.toml"]),
        &[
            "`sea.state.significant_height_m`",
            "the deck replays sea.record (deck.csv), which does not use it",
        ],
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_deck_record_error_names_the_file_s_line() {
    let dir = scratch("record-line");
    // Line 4 repeats line 3's time.
    std::fs::write(
        dir.join("deck.csv"),
        "time_s,roll_deg,pitch_deg,heave_m\n0,0,0,0\n0.5,1,0,0\n0.5,2,0,0\n1,0,0,0\n",
    )
    .unwrap();
    std::fs::write(dir.join("c.toml"), "[sea]\nrecord = \"deck.csv\"\n").unwrap();
    let out = cli_in(&dir, &["run", "c.toml"]);
    refused(
        &out,
        &["deck record deck.csv, line 4: time_s must increase strictly (0.5 after 0.5)"],
    );
    assert!(!out.stderr.contains("line 0"), "{}", out.stderr);
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The lists of a configuration (variable length: an extra element is another entry).
const LISTS: [&str; 3] = ["channel.outages", "hw.ros2.connect", "hw.ros2.listen"];

/// Every fixed-length array of the full configuration, given one element too many and one
/// of the wrong type: refused naming the key with both lengths. The arrays are those
/// `--print-config` writes for `configs/sea.toml` (every table of a trial, the sea's and
/// the vessel's included) and for `configs/hw-dry-run.toml --hw` (the `[hw]` table), and
/// an element of `channel.outages` (`[hw]`, read from a TOML value, was refused already,
/// naming the leaf).
#[test]
fn every_fixed_length_array_refuses_an_extra_element_naming_the_key() {
    let dir = scratch("arrays");
    let configs = Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs");
    let mut tried: Vec<String> = Vec::new();
    for (file, hw) in [("sea.toml", false), ("hw-dry-run.toml", true)] {
        let path = configs.join(file);
        let mut args = vec!["run", path.to_str().unwrap(), "--print-config"];
        if hw {
            args.push("--hw");
        }
        let printed = cli_in(&dir, &args);
        assert_eq!(printed.code, Some(0), "{}", printed.stderr);
        let mut text = printed
            .stdout
            .replace("outages = []", "outages = [[1.0, 2.0]]");
        if !text.contains("outages = [[1.0, 2.0]]") {
            text.push_str("[channel]\noutages = [[1.0, 2.0]]\n");
        }
        let lines: Vec<&str> = text.lines().collect();
        let mut table = String::new();
        for (i, line) in lines.iter().enumerate() {
            if let Some(t) = line.strip_prefix('[').and_then(|l| l.strip_suffix(']')) {
                table = t.to_string();
                continue;
            }
            let Some((name, value)) = line.split_once(" = ") else {
                continue;
            };
            if !value.starts_with('[') {
                continue;
            }
            let key = if table.is_empty() {
                name.to_string()
            } else {
                format!("{table}.{name}")
            };
            let (key, value, n, longer) = if LISTS.contains(&key.as_str()) {
                if key != "channel.outages" {
                    continue;
                }
                // The list's first entry, itself a pair.
                (
                    format!("{key}[0]"),
                    value,
                    2,
                    format!("{name} = [[1.0, 2.0, \"junk\", [1, 2]]]"),
                )
            } else {
                let n = value.matches(',').count() + 1;
                let longer = format!(
                    "{name} = {}, \"junk\", [1, 2]]",
                    value.trim_end_matches(']')
                );
                (key, value, n, longer)
            };
            if tried.contains(&key) {
                continue;
            }
            assert!(!value.is_empty());
            let mut changed = lines.clone();
            changed[i] = &longer;
            std::fs::write(dir.join("c.toml"), changed.join("\n")).unwrap();
            let mut args = vec!["run", "c.toml", "--print-config"];
            if hw {
                args.push("--hw");
            }
            let out = cli_in(&dir, &args);
            if hw && key.starts_with("hw.") {
                // `[hw]` is read from a TOML value, whose reader counts the elements itself.
                let leaf = format!("in `{}`", &key["hw.".len()..]);
                let found = format!("invalid length {}, expected fewer elements", n + 2);
                refused(&out, &["in [hw]", &found, &leaf]);
            } else {
                refused(
                    &out,
                    &[&format!(
                        "`{key}`: a fixed-length array: expected {n} elements, found {}",
                        n + 2
                    )],
                );
            }
            tried.push(key);
        }
    }
    eprintln!(
        "{} fixed-length arrays refused: {}",
        tried.len(),
        tried.join(", ")
    );
    assert_eq!(tried.len(), 22, "{tried:?}");
    for key in [
        "multirotor.model.thrust_range",
        "channel.outages[0]",
        "sea.vessel.damping_ratios",
        "sea.state.band",
        "hw.geofence.z",
        "hw.min_pad_firmware",
    ] {
        assert!(tried.iter().any(|k| k == key), "{key} not tried: {tried:?}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn run_refuses_to_write_its_deck_csv_over_its_own_configuration() {
    let dir = scratch("deck-csv-self");
    let text = "[sea.state]\nsignificant_height_m = 0.1\n";
    std::fs::write(dir.join("s.toml"), text).unwrap();
    for out_path in ["s.toml", "./s.toml"] {
        let out = cli_in(&dir, &["run", "s.toml", "--deck-csv", out_path]);
        refused(
            &out,
            &[&format!(
                "--deck-csv {out_path}: is the configuration (s.toml); writing it would overwrite the trial's own input"
            )],
        );
    }
    let out = cli_in(&dir, &["run", "s.toml", "--rrd", "s.toml"]);
    refused(
        &out,
        &["--rrd s.toml: is the configuration (s.toml); writing it would overwrite"],
    );
    assert_eq!(std::fs::read_to_string(dir.join("s.toml")).unwrap(), text);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn export_ocp_writes_one_file_per_solve_and_refuses_times_after_the_trial() {
    let dir = scratch("export");
    std::fs::write(dir.join("c.toml"), "[multirotor.mpc]\nrate_hz = 500.0\n").unwrap();
    let out = cli_in(
        &dir,
        &[
            "export-ocp",
            "--config",
            "c.toml",
            "--every",
            "0.002",
            "--until",
            "0.02",
            "-o",
            "out",
        ],
    );
    assert_eq!(out.code, Some(0), "{}", out.stderr);
    let printed: Vec<&str> = out.stdout.lines().collect();
    assert_eq!(printed.len(), 11, "{}", out.stdout);
    let files = std::fs::read_dir(dir.join("out")).unwrap().count();
    assert_eq!(files, 11, "{}", out.stdout);
    assert!(
        printed[1].ends_with("multirotor-proposed-s0-t00.002.json"),
        "{}",
        printed[1]
    );
    // A requested time after the trial's end: refused, nothing written.
    let out = cli_in(
        &dir,
        &["export-ocp", "--at", "1", "--at", "25", "-o", "later"],
    );
    refused(
        &out,
        &[
            "--at 25: the trial ended at ",
            "before a solve of the multirotor at or after it; nothing written",
        ],
    );
    assert!(!dir.join("later").exists());
    // The tail of an --every window after the trial's end: said, with its count.
    let out = cli_in(&dir, &["export-ocp", "--every", "0.5", "-o", "tail"]);
    assert_eq!(out.code, Some(0), "{}", out.stderr);
    let written = out.stdout.lines().count();
    let missed = 61 - written;
    assert!(
        out.stderr.contains(&format!(
            "the {missed} requested times from {} s to 30 s have no solve, and no file",
            0.5 * written as f64
        )),
        "{written} written: {}",
        out.stderr
    );
    assert!(
        out.stderr.contains("warning: --every: the trial ended at "),
        "{}",
        out.stderr
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn flags_the_trial_would_ignore_are_refused_by_name() {
    let dir = scratch("flags");
    refused(
        &cli_in(&dir, &["run", "--realism-off", "servo"]),
        &["--realism-off servo: the trial runs the ideal simulator"],
    );
    refused(
        &cli_in(
            &dir,
            &[
                "experiment",
                "exp1",
                "--realism",
                "ideal",
                "--realism-off",
                "gust",
                "--out",
                "d",
            ],
        ),
        &["--realism-off gust: switches effects off the testbed, but --realism ideal"],
    );
    refused(
        &cli_in(&dir, &["run", "--gp", "online", "--strategy", "proposed"]),
        &["--gp online: strategy proposed uses no GP map"],
    );
    refused(
        &cli_in(&dir, &["experiment", "exp3", "--starts", "4", "--out", "d"]),
        &["--starts 4: more platform starts than the experiment has (exp3 has 3)"],
    );
    std::fs::write(
        dir.join("usv.toml"),
        "[platform.usv.model]\nmass_kg = 70.0\n",
    )
    .unwrap();
    refused(
        &cli_in(&dir, &["run", "usv.toml"]),
        &[
            "`platform.usv.model.mass_kg`",
            "platform.carrier is \"unicycle\", which does not use it",
        ],
    );
    let mut csv = String::from("qx,qy,t_wave,tilt_deg\n");
    for i in 0..30 {
        let (qx, t) = (-0.5 + f64::from(i) / 29.0, 0.07 * f64::from(i));
        csv.push_str(&format!("{qx},{},{t},{}\n", -qx, 2.0 + qx));
    }
    std::fs::write(dir.join("s.csv"), &csv).unwrap();
    for flag in ["--points", "--noise-deg"] {
        refused(
            &cli_in(
                &dir,
                &["train-gp", "--csv", "s.csv", flag, "10", "--out", "m.json"],
            ),
            &[flag, "--csv"],
        );
    }
    // Redundant, not misleading: warned about by name.
    let out = cli_in(
        &dir,
        &[
            "train-gp",
            "--csv",
            "s.csv",
            "--subsample",
            "100",
            "--restarts",
            "0",
            "--out",
            "m.json",
        ],
    );
    assert_eq!(out.code, Some(0), "{}", out.stderr);
    assert!(
        out.stderr
            .contains("warning: --subsample 100: s.csv has only 30 rows; fitting all of them"),
        "{}",
        out.stderr
    );
    assert!(
        out.stdout.contains("fitted a GP to 30 samples"),
        "{}",
        out.stdout
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn messages_list_every_experiment_and_take_an_effect_s_other_keys_from_the_testbed() {
    let dir = scratch("messages");
    refused(
        &cli_in(&dir, &["experiment", "exp4", "--out", "d"]),
        &["unknown experiment `exp4` (valid: exp1, exp2, exp3, comms, waves, sea)"],
    );
    std::fs::write(
        dir.join("servo.toml"),
        "[realism.servo]\nbacklash_deg = 2.0\n",
    )
    .unwrap();
    let out = cli_in(&dir, &["run", "servo.toml", "--print-config"]);
    assert_eq!(out.code, Some(0), "{}", out.stderr);
    assert!(
        out.stdout
            .contains("[realism.servo]\ntime_constant_secs = 0.05\nbacklash_deg = 2.0\n"),
        "{}",
        out.stdout
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn an_instance_s_scalar_field_is_named_without_an_index() {
    let dir = scratch("scalar");
    let out = cli_in(&dir, &["export-ocp", "--at", "0", "-o", "i.json"]);
    assert_eq!(out.code, Some(0), "{}", out.stderr);
    let mut inst: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("i.json")).unwrap()).unwrap();
    inst["multirotor"]["speed_penalty"] = (-1.0).into();
    std::fs::write(dir.join("bad.json"), inst.to_string()).unwrap();
    let out = cli_in(&dir, &["solve", "bad.json"]);
    refused(
        &out,
        &["instance field `multirotor.speed_penalty`: must be ≥ 0, got -1"],
    );
    assert!(!out.stderr.contains("speed_penalty[0]"), "{}", out.stderr);
    std::fs::remove_dir_all(&dir).unwrap();
}
