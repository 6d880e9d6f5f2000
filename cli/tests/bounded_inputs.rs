//! Every file reader of `dmpc-cli` against an endless stream (`/dev/zero`), and the other
//! size bounds: each run is refused by a message naming the file and its limit. The
//! binary runs under `ulimit -v` (2 GB of address space), so a reader that swallows the
//! stream fails its allocation and the message check instead of growing until the
//! machine is out of memory.

#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

/// Address space the binary may use, kB (`ulimit -v`): far above a trial's needs and the
/// largest file limit (64 MB), far below what reading a stream whole would take.
const ADDRESS_SPACE_KB: u64 = 2_000_000;

struct Outcome {
    code: Option<i32>,
    stderr: String,
}

fn dmpc_cli(args: &[&str], dir: &Path) -> Outcome {
    let script = format!("ulimit -v {ADDRESS_SPACE_KB} && exec \"$0\" \"$@\"");
    let out = Command::new("sh")
        .arg("-c")
        .arg(script)
        .arg(env!("CARGO_BIN_EXE_dmpc-cli"))
        .args(args)
        .current_dir(dir)
        .stdin(Stdio::null())
        .output()
        .unwrap();
    Outcome {
        code: out.status.code(),
        stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
    }
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("dmpc-bounded-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// `dmpc-cli args` exits 1 with `error: <expected>` as its first line.
fn refused(args: &[&str], dir: &Path, expected: &str) {
    let out = dmpc_cli(args, dir);
    assert_eq!(
        out.code,
        Some(1),
        "`dmpc-cli {}`: {}",
        args.join(" "),
        out.stderr
    );
    let first = out.stderr.lines().next().unwrap_or_default();
    assert_eq!(
        first,
        format!("error: {expected}"),
        "`dmpc-cli {}`",
        args.join(" ")
    );
}

fn too_large(what: &str, limit: &str) -> String {
    format!(
        "the {what} /dev/zero is larger than the limit of {limit} for this kind of file; reading stopped there (is it the right file?)"
    )
}

#[test]
fn every_reader_refuses_an_endless_stream_at_its_limit() {
    let dir = scratch("streams");
    let config = too_large("configuration", "1.0 MB (1000000 bytes)");
    let instance = too_large("instance file", "64.0 MB (64000000 bytes)");
    let record = too_large("deck record", "64.0 MB (64000000 bytes)");
    let model = too_large("GP model file", "16.0 MB (16000000 bytes)");
    refused(&["solve", "/dev/zero"], &dir, &instance);
    refused(&["run", "/dev/zero"], &dir, &config);
    refused(&["run", "/dev/zero", "--hw"], &dir, &config);
    refused(
        &[
            "experiment",
            "exp1",
            "--config",
            "/dev/zero",
            "--out",
            "exp",
        ],
        &dir,
        &config,
    );
    refused(
        &["train-gp", "--csv", "/dev/zero", "--out", "m.json"],
        &dir,
        &too_large("sample CSV", "64.0 MB (64000000 bytes)"),
    );
    refused(
        &[
            "pad",
            "--port",
            "/nonexistent/tty",
            "wave",
            "--record",
            "/dev/zero",
        ],
        &dir,
        &format!("--record /dev/zero --from 0: {record}"),
    );
    refused(
        &[
            "pad",
            "--port",
            "/nonexistent/tty",
            "wave",
            "--sea",
            "/dev/zero",
        ],
        &dir,
        &format!("--sea: {config}"),
    );
    refused(
        &["peer", ".", "--ipopt", "/dev/zero"],
        &dir,
        &too_large("IPOPT results file", "64.0 MB (64000000 bytes)"),
    );
    refused(
        &["run", "--strategy", "gp-mean", "--gp", "/dev/zero"],
        &dir,
        &format!("loading the GP model /dev/zero: {model}"),
    );
    std::fs::write(
        dir.join("gp.toml"),
        "strategy = \"gp-mean\"\n[gp]\nmodel = \"/dev/zero\"\n",
    )
    .unwrap();
    refused(
        &["run", "gp.toml"],
        &dir,
        &format!("loading the GP model /dev/zero: {model}"),
    );
    let sea = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../configs/sea.toml"))
        .unwrap()
        // The table's header line, not its mentions in comments.
        .replace(
            "\n[sea.state]\n",
            "\n[sea]\nrecord = \"/dev/zero\"\n\n[sea.state]\n",
        );
    std::fs::write(dir.join("sea.toml"), sea).unwrap();
    let out = dmpc_cli(&["run", "sea.toml"], &dir);
    assert_eq!(out.code, Some(1), "{}", out.stderr);
    assert!(out.stderr.contains(&record), "{}", out.stderr);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_missing_file_names_its_kind_and_prints_the_os_error_once() {
    let dir = scratch("missing");
    let os = "No such file or directory (os error 2)";
    refused(
        &["solve", "nothing.json"],
        &dir,
        &format!("cannot read the instance file nothing.json: {os}"),
    );
    refused(
        &["run", "nothing.toml"],
        &dir,
        &format!("cannot read the configuration nothing.toml: {os}"),
    );
    std::fs::write(
        dir.join("sea.toml"),
        "[platform]\ncarrier = \"usv\"\n[sea]\nrecord = \"nothing.csv\"\n",
    )
    .unwrap();
    let out = dmpc_cli(&["run", "sea.toml"], &dir);
    assert_eq!(out.code, Some(1), "{}", out.stderr);
    assert_eq!(out.stderr.matches("os error").count(), 1, "{}", out.stderr);
    assert!(
        out.stderr
            .contains(&format!("cannot read the deck record nothing.csv: {os}")),
        "{}",
        out.stderr
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn train_gp_checks_out_before_fitting_and_estimates_the_fit() {
    let dir = scratch("train");
    std::fs::create_dir_all(dir.join("models")).unwrap();
    // 2000 points would fit for over an hour before a bad --out was noticed.
    refused(
        &["train-gp", "--points", "2000", "--out", "models"],
        &dir,
        "--out models: is a directory; give the model file's name (e.g. models/gp.json)",
    );
    refused(
        &[
            "train-gp",
            "--points",
            "2000",
            "--out",
            "no/such/dir/gp.json",
        ],
        &dir,
        "--out no/such/dir/gp.json: cannot be written: No such file or directory (os error 2)",
    );
    std::fs::write(
        dir.join("s.csv"),
        "qx,qy,t_wave,tilt_deg\n0.1,0.2,0.3,2\n0.2,0.1,0.5,3\n0.3,0.0,1.1,4\n",
    )
    .unwrap();
    refused(
        &["train-gp", "--csv", "s.csv", "--out", "./s.csv"],
        &dir,
        "--out ./s.csv: is the --csv input; the model would overwrite the samples",
    );
    assert!(
        std::fs::read_to_string(dir.join("s.csv"))
            .unwrap()
            .starts_with("qx,")
    );
    assert!(!dir.join("no").exists());
    // An accepted size: the estimate is printed before the fit.
    let out = dmpc_cli(
        &[
            "train-gp",
            "--points",
            "20",
            "--restarts",
            "0",
            "--out",
            "m.json",
        ],
        &dir,
    );
    assert_eq!(out.code, Some(0), "{}", out.stderr);
    assert!(
        out.stderr.contains(
            "fitting an exact GP to 20 samples: 1 starts, O(n³) per likelihood evaluation; expect under a second on one core and 32 kB of memory"
        ),
        "{}",
        out.stderr
    );
    assert!(dir.join("m.json").is_file());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_kernel_sum_of_10000_terms_is_refused_before_the_trial() {
    let dir = scratch("kernel");
    let term = r#"{ "type": "squared_exponential", "length_scales": [0.5, 0.5, 0.5] }"#;
    let model = format!(
        r#"{{ "version": 1, "kernel": {{ "type": "sum", "terms": [{}] }},
            "noise_variance": 1e-4, "prior_mean": {{ "type": "data_mean" }},
            "inputs": [[0.0, 0.0, 0.0], [0.5, 0.1, 1.0]], "targets": [0.001, 0.002] }}"#,
        vec![term; 10_000].join(",")
    );
    std::fs::write(dir.join("sum.json"), model).unwrap();
    let out = dmpc_cli(&["run", "--strategy", "gp-mean", "--gp", "sum.json"], &dir);
    assert_eq!(out.code, Some(1), "{}", out.stderr);
    assert!(
        out.stderr.starts_with(
            "error: loading the GP model sum.json: invalid `kernel`: 10001 nodes (leaves, sums and products) exceed the limit of 32"
        ),
        "{}",
        out.stderr
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn huge_values_are_cut_in_messages() {
    let dir = scratch("huge");
    // A 301-digit number, as Rust writes 1e300.
    let out = dmpc_cli(&["run", "--platform-start", "1e300", "0"], &dir);
    assert_eq!(out.code, Some(1), "{}", out.stderr);
    assert!(out.stderr.contains("1e300"), "{}", out.stderr);
    assert!(
        !out.stderr.contains("00000000000000000000000000"),
        "{}",
        out.stderr
    );
    // A 10 MB value in a file.
    let csv = format!("{}\n0,0,0,1\n", "x".repeat(10_000_000));
    std::fs::write(dir.join("big.csv"), csv).unwrap();
    let out = dmpc_cli(&["train-gp", "--csv", "big.csv", "--out", "m.json"], &dir);
    assert_eq!(out.code, Some(1), "{}", out.stderr);
    assert!(
        out.stderr.len() < 1000,
        "{} bytes of stderr",
        out.stderr.len()
    );
    assert!(out.stderr.contains("…(10000002 bytes)"), "{}", out.stderr);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn demo_is_bounded_as_run_is_and_fails_when_its_mpc_does() {
    let dir = scratch("demo");
    refused(
        &["demo", "--duration", "1e300"],
        &dir,
        "--duration: more than 1e8 simulator steps (checked as `run` checks time_limit_secs)",
    );
    refused(
        &["demo", "--horizon", "1000000"],
        &dir,
        "--horizon: must be in 2..=500, got 1000000 (checked as `run` checks multirotor.mpc.horizon)",
    );
    // Goals the MPC cannot fly to (every step was a NumericalFailure, exit 0).
    refused(
        &["demo", "--goal-x", "NaN"],
        &dir,
        "--goal-x: must be finite, got NaN (checked as `run` checks multirotor.start_m[0])",
    );
    refused(
        &["demo", "--z-c=-1e300"],
        &dir,
        "the goal (--goal-x, --goal-y, --z-c): the multirotor must start above the deck (checked as `run` checks multirotor.start_m)",
    );
    let out = dmpc_cli(&["demo", "--goal-x", "1e300"], &dir);
    assert_eq!(out.code, Some(1), "{}", out.stderr);
    assert!(
        out.stderr
            .starts_with("error: the goal (--goal-x, --goal-y, --z-c): outside the arena ±"),
        "{}",
        out.stderr
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
