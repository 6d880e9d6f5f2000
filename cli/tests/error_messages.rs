//! Error messages name each cause once: a message does not repeat the source error that
//! its chain prints after it (never "(os error 2): …(os error 2)").

#![allow(clippy::unwrap_used)]

use std::process::Command;

fn stderr_of(args: &[&str]) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_dmpc-cli"))
        .args(args)
        .output()
        .unwrap();
    assert!(!out.status.success(), "dmpc-cli {args:?} succeeded");
    String::from_utf8_lossy(&out.stderr).into_owned()
}

fn once(text: &str, needle: &str) {
    assert_eq!(
        text.matches(needle).count(),
        1,
        "`{needle}` once in: {text}"
    );
}

#[test]
fn a_missing_file_prints_the_os_error_once() {
    let missing = std::env::temp_dir().join("dmpc-no-such-dir/no-such-file");
    let m = missing.to_str().unwrap();
    for args in [
        &["run", "--strategy", "gp-mean", "--gp", m][..],
        &["train-gp", "--csv", m, "--out", m],
        &["experiment", "exp2", "--out", m, "--config", m],
        &["solve", m],
        &["run", m],
        &["pad", "--port", m, "wave", "--record", m],
        &["peer", ".", "--ipopt", m],
    ] {
        let err = stderr_of(args);
        assert!(err.contains("no-such-file"), "{err}");
        once(&err, "os error 2");
    }
    // The serial port's error has no OS code, but its words appear once as well.
    let err = stderr_of(&["pad", "--port", m, "ping"]);
    once(&err, "No such file or directory");
}

/// `{:#}` of an error: its message and its sources', as the CLI prints them.
fn chain(e: impl std::error::Error + Send + Sync + 'static) -> String {
    format!("{:#}", anyhow::Error::new(e))
}

#[test]
fn every_error_with_a_source_leaves_it_to_the_chain() {
    let os = || std::io::Error::from_raw_os_error(2);
    let io = hw::HwError::Io(os());
    let texts = [
        chain(gp::GpError::Io(os())),
        chain(dmpc::sim::SimError::Gp(gp::GpError::Io(os()))),
        chain(hw::HwError::Io(os())),
        chain(hw::HwError::Disconnected {
            attempts: 3,
            source: os(),
        }),
        chain(dmpc_cli::hwrun::HwRunError::PadLink {
            port: "/dev/ttyACM0".into(),
            source: io,
        }),
        chain(dmpc_cli::hwrun::HwRunError::PoseSource(hw::HwError::Io(
            os(),
        ))),
        chain(dmpc_cli::hwrun::HwRunError::Ground(hw::HwError::Io(os()))),
        chain(dmpc_cli::hwrun::HwRunError::Agents(Box::new(os()))),
    ];
    for t in &texts {
        once(t, "os error 2");
    }
    assert_eq!(
        texts[4],
        "pre-flight: pad on /dev/ttyACM0: I/O error on the pad link: No such file or directory (os error 2)"
    );
    // The JSON error of a model file too.
    let json = serde_json::from_str::<serde_json::Value>("{").unwrap_err();
    let t = chain(gp::GpError::Json(json));
    once(&t, "EOF while parsing");
    assert!(t.starts_with("model file: "), "{t}");
}
