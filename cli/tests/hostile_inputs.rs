//! Hostile inputs against the `dmpc-cli` binary, counted: every bad configuration value,
//! argument and file must be refused with exit status 1 or 2 (never a panic, never a
//! hang, never a silent run), with a message naming the field or the cause, and with an
//! OS error printed once.
//!
//! Three families, each generated rather than hand-picked where possible:
//! * every numeric key of the full configuration (`run --print-config`) set to NaN, ±∞
//!   and ±1e300 (and integer keys to 4e9): refused, naming the key;
//! * a table of bad arguments and files (sizes, windows, paths, malformed CSV, model and
//!   instance files);
//! * every numeric leaf of an exported instance file set to ±1e300 and −1: refused with a
//!   named field or solved, never a panic or a zero exit on a failed solve.
//!
//! `cargo test -p dmpc-cli --test hostile_inputs -- --nocapture` prints the counts.

#![allow(clippy::unwrap_used)]

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// The longest any refused input may take (a refusal is immediate; the bound catches hangs).
const TIMEOUT: Duration = Duration::from_secs(60);

struct Outcome {
    code: Option<i32>,
    stdout: String,
    stderr: String,
}

fn run(args: &[&str], dir: &Path) -> Outcome {
    let mut child = Command::new(env!("CARGO_BIN_EXE_dmpc-cli"))
        .args(args)
        .current_dir(dir)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let start = Instant::now();
    let status = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break status;
        }
        if start.elapsed() > TIMEOUT {
            child.kill().ok();
            panic!(
                "`dmpc-cli {}` still running after {TIMEOUT:?}",
                args.join(" ")
            );
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    let mut stdout = String::new();
    let mut stderr = String::new();
    child
        .stdout
        .take()
        .unwrap()
        .read_to_string(&mut stdout)
        .unwrap();
    child
        .stderr
        .take()
        .unwrap()
        .read_to_string(&mut stderr)
        .unwrap();
    Outcome {
        code: status.code(),
        stdout,
        stderr,
    }
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("dmpc-hostile-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Why `out` is not a clean refusal that mentions every one of `expect`, if it is not.
fn refusal_problem(out: &Outcome, expect: &[&str]) -> Option<String> {
    match out.code {
        Some(1 | 2) => {}
        Some(0) => return Some(format!("accepted (exit 0): {}", head(&out.stdout))),
        other => return Some(format!("exit {other:?}: {}", head(&out.stderr))),
    }
    if out.stderr.contains("panicked") {
        return Some(format!("panicked: {}", head(&out.stderr)));
    }
    if out.stderr.matches("os error").count() > 1 {
        return Some(format!("OS error printed twice: {}", head(&out.stderr)));
    }
    for e in expect {
        if !out.stderr.contains(e) {
            return Some(format!("message lacks `{e}`: {}", head(&out.stderr)));
        }
    }
    None
}

fn head(s: &str) -> String {
    s.chars().take(300).collect()
}

/// The numeric keys of a printed configuration: (line index, key path, leaf name, value
/// text, whether it is an integer, whether it is an array's first element).
fn numeric_keys(toml: &str) -> Vec<(usize, String, String, bool)> {
    let mut table = String::new();
    let mut keys = Vec::new();
    for (i, line) in toml.lines().enumerate() {
        if let Some(t) = line.strip_prefix('[').and_then(|l| l.strip_suffix(']')) {
            table = t.to_string();
            continue;
        }
        let Some((name, value)) = line.split_once(" = ") else {
            continue;
        };
        let first = value
            .trim_start_matches('[')
            .split(',')
            .next()
            .unwrap_or("")
            .trim();
        let first = first.trim_end_matches(']');
        if first.parse::<f64>().is_err() || name == "seed" || name == "train_seed" {
            continue;
        }
        let path = if table.is_empty() {
            name.to_string()
        } else {
            format!("{table}.{name}")
        };
        keys.push((i, path, name.to_string(), !first.contains('.')));
    }
    keys
}

/// Replaces the value (or an array's first element) on line `i` with `v`.
fn mutate(toml: &str, i: usize, v: &str) -> String {
    let mut lines: Vec<String> = toml.lines().map(str::to_string).collect();
    let (name, value) = lines[i].split_once(" = ").unwrap();
    let value = if let Some(rest) = value.strip_prefix('[') {
        let tail = rest.find([',', ']']).map_or("]", |k| &rest[k..]);
        format!("[{v}{tail}")
    } else {
        v.to_string()
    };
    lines[i] = format!("{name} = {value}");
    lines.join("\n")
}

#[test]
fn every_numeric_configuration_key_refuses_non_finite_and_absurd_values_by_name() {
    let dir = scratch("config");
    // With the testbed's realism tables, so their keys are tried too.
    let printed = run(&["run", "--print-config", "--realism", "testbed"], &dir);
    assert_eq!(printed.code, Some(0), "{}", printed.stderr);
    assert!(
        printed.stdout.contains("[realism.contact]"),
        "{}",
        printed.stdout
    );
    let keys = numeric_keys(&printed.stdout);
    assert!(keys.len() > 60, "only {} numeric keys found", keys.len());
    let (mut tried, mut problems) = (0, Vec::new());
    for (i, path, name, integer) in &keys {
        let values: &[&str] = if *integer {
            &["4000000000"]
        } else {
            &["nan", "inf", "-inf", "1e300", "-1e300"]
        };
        for v in values {
            // Integer keys that count without bound by design are not sizes.
            if *integer && path.ends_with("outages") {
                continue;
            }
            let file = dir.join("mutated.toml");
            std::fs::write(&file, mutate(&printed.stdout, *i, v)).unwrap();
            let out = run(&["run", file.to_str().unwrap(), "--json"], &dir);
            tried += 1;
            // A consistency check may name the field the value contradicts instead.
            let contradicted = match path.as_str() {
                "multirotor.feet_offset_m" | "platform.deck_height_m" => "multirotor.start_m",
                "multirotor.model.gravity" => "multirotor.model.thrust_range",
                _ => name.as_str(),
            };
            let problem = refusal_problem(&out, &[name.as_str()])
                .and_then(|p| refusal_problem(&out, &[contradicted]).map(|_| p));
            if let Some(p) = problem {
                problems.push(format!("{path} = {v}: {p}"));
            }
        }
    }
    println!(
        "configuration: {tried} hostile values over {} keys, {} not refused by name",
        keys.len(),
        problems.len()
    );
    assert!(
        problems.is_empty(),
        "{} of {tried}:\n{}",
        problems.len(),
        problems.join("\n")
    );
}

#[test]
fn bad_arguments_and_files_are_refused_naming_the_cause() {
    let dir = scratch("args");
    let files: &[(&str, &[u8])] = &[
        ("empty.json", b"{}"),
        ("garbage.json", b"\x00\xff not json"),
        ("header.csv", b"qx,qy\n1,2\n"),
        ("nan.csv", b"qx,qy,t_wave,tilt_deg\n0.1,0.2,nan,3\n"),
        ("short.csv", b"qx,qy,t_wave,tilt_deg\n0.1,0.2\n"),
        ("empty.csv", b""),
        ("one_row.csv", b"qx,qy,t_wave,tilt_deg\n0.1,0.2,0.3,4\n"),
        ("bad.toml", b"garbage = \n"),
        ("unknown.toml", b"[platform]\nstrat = [0.0, 0.0, 0.0]\n"),
        ("types.toml", b"seed = \"zero\"\n"),
        ("outage.toml", b"[channel]\noutages = [[3.0, 1.0]]\n"),
        ("drop.toml", b"[channel]\ndrop_probability = 1.5\n"),
    ];
    for (name, body) in files {
        std::fs::write(dir.join(name), body).unwrap();
    }
    let cases: &[(&[&str], &[&str])] = &[
        // Configuration files and run arguments.
        (&["run", "missing.toml"], &["missing.toml"]),
        (&["run", "bad.toml"], &["bad.toml", "TOML"]),
        (&["run", "unknown.toml"], &["strat"]),
        (&["run", "types.toml"], &["seed"]),
        (&["run", "outage.toml"], &["channel.outages[0]"]),
        (&["run", "drop.toml"], &["channel.drop_probability"]),
        (
            &["run", "--platform-start", "nan", "0"],
            &["platform.start[0]"],
        ),
        (&["run", "--platform-start", "4", "0"], &["platform.start"]),
        (&["run", "--strategy", "fastest"], &["fastest"]),
        (&["run", "--realism", "wild"], &["wild", "testbed"]),
        (
            &["run", "--realism-off", "wind"],
            &["wind", "ground_effect"],
        ),
        (
            &[
                "experiment",
                "exp1",
                "--out",
                "d",
                "--realism-off",
                "actuator_lag,thrust_error,command_latency,gust,ground_effect,mocap,servo,contact",
            ],
            &["--realism-off", "--realism ideal"],
        ),
        (
            &["run", "--strategy", "gp-mean", "--gp", "missing.json"],
            &["missing.json"],
        ),
        (
            &["run", "--strategy", "gp-mean", "--gp", "empty.json"],
            &["version"],
        ),
        (
            &["run", "--strategy", "gp-mean", "--gp", "garbage.json"],
            &["garbage.json"],
        ),
        // train-gp: sizes, files, values.
        (
            &["train-gp", "--out", "m.json", "--points", "0"],
            &["--points"],
        ),
        (
            &["train-gp", "--out", "m.json", "--points", "1000000"],
            &["--points"],
        ),
        (
            &["train-gp", "--out", "m.json", "--restarts", "100000"],
            &["--restarts"],
        ),
        (
            &["train-gp", "--out", "m.json", "--noise-deg=-1"],
            &["--noise-deg"],
        ),
        (
            &["train-gp", "--out", "m.json", "--noise-deg=nan"],
            &["--noise-deg"],
        ),
        (
            &["train-gp", "--out", "no/such/dir/m.json", "--points", "10"],
            &["no/such/dir/m.json"],
        ),
        (
            &["train-gp", "--out", "m.json", "--csv", "missing.csv"],
            &["missing.csv"],
        ),
        (
            &["train-gp", "--out", "m.json", "--csv", "header.csv"],
            &["qx,qy,t_wave,tilt_deg"],
        ),
        (
            &["train-gp", "--out", "m.json", "--csv", "nan.csv"],
            &["line 2"],
        ),
        (
            &["train-gp", "--out", "m.json", "--csv", "short.csv"],
            &["line 2"],
        ),
        (
            &["train-gp", "--out", "m.json", "--csv", "empty.csv"],
            &["empty.csv"],
        ),
        (
            &["train-gp", "--out", "m.json", "--csv", "one_row.csv"],
            &["one_row.csv"],
        ),
        // experiment: names, sizes.
        (&["experiment", "exp9", "--out", "d"], &["exp9"]),
        (
            &["experiment", "exp1", "--out", "d", "--trials", "0"],
            &["--trials"],
        ),
        (
            &["experiment", "exp1", "--out", "d", "--trials", "4000000000"],
            &["--trials"],
        ),
        (
            &["experiment", "exp1", "--out", "d", "--jobs", "10000"],
            &["--jobs"],
        ),
        (
            &["experiment", "exp1", "--out", "d", "--jobs", "0"],
            &["--jobs"],
        ),
        (
            &[
                "experiment",
                "exp1",
                "--out",
                "d",
                "--config",
                "missing.toml",
            ],
            &["missing.toml"],
        ),
        // export-ocp: windows and steps.
        (
            &["export-ocp", "--out", "x", "--every", "1e-9"],
            &["--every"],
        ),
        (&["export-ocp", "--out", "x", "--every", "0"], &["--every"]),
        (
            &["export-ocp", "--out", "x", "--every", "1", "--until", "1e9"],
            &["--until"],
        ),
        (
            &[
                "export-ocp",
                "--out",
                "x",
                "--every",
                "1",
                "--from",
                "5",
                "--until",
                "2",
            ],
            &["--from"],
        ),
        (
            &["export-ocp", "--out", "x", "--every", "1", "--from", "nan"],
            &["--from"],
        ),
        (
            &["export-ocp", "--out", "x", "--every", "1", "--until=-3"],
            &["--until"],
        ),
        (&["export-ocp", "--out", "x.json", "--at=-1"], &["--at"]),
        (&["export-ocp", "--out", "x.json", "--at", "nan"], &["--at"]),
        // solve: files and repeats.
        (&["solve", "missing.json"], &["missing.json"]),
        (&["solve", "empty.json"], &["`problem`", "`agent`"]),
        (&["solve", "garbage.json"], &["instance"]),
        // pad: devices and limits.
        (
            &["pad", "--port", "/dev/no-such-pad", "ping"],
            &["/dev/no-such-pad"],
        ),
        (
            &["pad", "--emulator", "set", "--pitch-deg", "nan"],
            &["pitch"],
        ),
    ];
    let mut problems = Vec::new();
    for (args, expect) in cases {
        let out = run(args, &dir);
        if let Some(p) = refusal_problem(&out, expect) {
            problems.push(format!("dmpc-cli {}: {p}", args.join(" ")));
        }
    }
    println!(
        "arguments and files: {} hostile inputs, {} not refused by cause",
        cases.len(),
        problems.len()
    );
    assert!(
        problems.is_empty(),
        "{} of {}:\n{}",
        problems.len(),
        cases.len(),
        problems.join("\n")
    );
}

/// Every numeric leaf of `v`, as a JSON pointer.
fn numeric_leaves(v: &serde_json::Value, at: String, out: &mut Vec<String>) {
    match v {
        serde_json::Value::Number(_) => out.push(at),
        serde_json::Value::Array(a) => {
            // The first and last elements of long arrays stand for the rest.
            let n = a.len();
            for (i, x) in a.iter().enumerate() {
                if i < 2 || i + 1 == n {
                    numeric_leaves(x, format!("{at}/{i}"), out);
                }
            }
        }
        serde_json::Value::Object(o) => {
            for (k, x) in o {
                numeric_leaves(x, format!("{at}/{k}"), out);
            }
        }
        _ => {}
    }
}

#[test]
fn every_numeric_field_of_an_instance_file_is_checked_or_solved_never_a_panic() {
    let dir = scratch("instance");
    for agent in ["multirotor", "platform"] {
        let file = dir.join(format!("{agent}.json"));
        let out = run(
            &[
                "export-ocp",
                "--agent",
                agent,
                "--at",
                "1.0",
                "--out",
                file.to_str().unwrap(),
            ],
            &dir,
        );
        assert_eq!(out.code, Some(0), "{}", out.stderr);
        for repeat in ["0", "1000000000"] {
            let out = run(&["solve", file.to_str().unwrap(), "--repeat", repeat], &dir);
            assert!(
                refusal_problem(&out, &["--repeat"]).is_none(),
                "--repeat {repeat}: {}",
                out.stderr
            );
        }
        let base: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&file).unwrap()).unwrap();
        let mut leaves = Vec::new();
        numeric_leaves(&base, String::new(), &mut leaves);
        let (mut refused, mut solved, mut problems) = (0, 0, Vec::new());
        for leaf in &leaves {
            for v in [1e300, -1e300, -1.0] {
                let mut m = base.clone();
                *m.pointer_mut(leaf).unwrap() = serde_json::json!(v);
                let mutated = dir.join("mutated.json");
                std::fs::write(&mutated, serde_json::to_string(&m).unwrap()).unwrap();
                let out = run(&["solve", mutated.to_str().unwrap(), "--json"], &dir);
                match out.code {
                    Some(0) => {
                        // A zero exit is a converged solve with finite numbers.
                        let r: serde_json::Value = serde_json::from_str(&out.stdout).unwrap();
                        let ok = r["objective"].as_f64().is_some_and(f64::is_finite);
                        if ok {
                            solved += 1
                        } else {
                            problems.push(format!(
                                "{agent} {leaf} = {v}: exit 0 with {}",
                                head(&out.stdout)
                            ))
                        }
                    }
                    Some(1 | 2)
                        if !out.stderr.contains("panicked") && !out.stderr.trim().is_empty() =>
                    {
                        refused += 1
                    }
                    _ => problems.push(format!(
                        "{agent} {leaf} = {v}: exit {:?}: {}",
                        out.code,
                        head(&out.stderr)
                    )),
                }
            }
        }
        println!(
            "{agent} instance: {} leaves × 3 values: {refused} refused, {solved} solved, {} problems",
            leaves.len(),
            problems.len()
        );
        assert!(problems.is_empty(), "{}", problems.join("\n"));
    }
}
