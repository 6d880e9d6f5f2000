//! What the multi-process tests share: the `dmpc-cli` binary and its JSON output, free
//! loopback ports, a node's process read line by line, and the files and endpoints of one
//! system of nodes (each test file adds how it starts them).

#![allow(dead_code, clippy::unwrap_used)]

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdout, Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::Value;

/// The `dmpc-cli` binary under test: this build's, or the one `DMPC_CLI_EXE` names (to
/// run these tests against another build, e.g. to see a new test fail on an old one).
pub fn exe() -> &'static str {
    static EXE: std::sync::OnceLock<String> = std::sync::OnceLock::new();
    EXE.get_or_init(|| {
        std::env::var("DMPC_CLI_EXE").unwrap_or_else(|_| env!("CARGO_BIN_EXE_dmpc-cli").into())
    })
}

/// Runs `dmpc-cli args`, asserts success and parses its standard output as JSON.
pub fn json_of(args: &[&str]) -> Value {
    let out = Command::new(exe()).args(args).output().unwrap();
    assert!(
        out.status.success(),
        "dmpc-cli {args:?} failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

/// A TCP port free on loopback right now.
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// One node's process, with its stdout read line by line.
pub struct Proc {
    pub child: Child,
    pub stdout: BufReader<ChildStdout>,
}

/// A node left running by a failed test would hold its ports and CPU for the rest of the
/// suite (seen: orphaned worlds from a panicked test slowed the real-time tests after
/// them): a `Proc` dropped before its process ended kills it.
impl Drop for Proc {
    fn drop(&mut self) {
        if matches!(self.child.try_wait(), Ok(None)) {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

impl Proc {
    pub fn spawn(args: &[String], stderr: &Path) -> Proc {
        let mut child = Command::new(exe())
            .args(args)
            .stdout(Stdio::piped())
            .stderr(std::fs::File::create(stderr).unwrap())
            .spawn()
            .unwrap();
        let stdout = BufReader::new(child.stdout.take().unwrap());
        Proc { child, stdout }
    }

    /// Blocks until the node says it is running.
    pub fn wait_running(&mut self) {
        let mut line = String::new();
        loop {
            line.clear();
            assert!(
                self.stdout.read_line(&mut line).unwrap() > 0,
                "exited before running"
            );
            if line.contains(": running") {
                return;
            }
        }
    }

    /// Waits for a successful exit, killing the process after `within`.
    pub fn wait(mut self, within: Duration) {
        let deadline = Instant::now() + within;
        loop {
            if let Some(status) = self.child.try_wait().unwrap() {
                assert!(status.success(), "{status}");
                return;
            }
            if Instant::now() > deadline {
                self.child.kill().ok();
                panic!("did not finish within {within:?}");
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

/// One system of nodes on loopback: its scratch directory (reports and each node's
/// stderr; removed on drop), configuration, key prefix and the two listening endpoints.
pub struct System {
    pub dir: PathBuf,
    pub config: PathBuf,
    pub prefix: String,
    pub world_ep: String,
    pub multirotor_ep: String,
}

impl System {
    /// A system in `dir` (created) with `config`, under the key prefix `prefix`.
    pub fn at(dir: PathBuf, config: PathBuf, prefix: String) -> System {
        std::fs::create_dir_all(&dir).unwrap();
        System {
            dir,
            config,
            prefix,
            world_ep: format!("tcp/127.0.0.1:{}", free_port()),
            multirotor_ep: format!("tcp/127.0.0.1:{}", free_port()),
        }
    }

    /// The arguments of one node: `node`, the configuration, the prefix, `extra`, and a
    /// report file `report` in the system's directory.
    pub fn args(&self, node: &[&str], report: &str, extra: &[&str]) -> Vec<String> {
        let mut a: Vec<String> = node.iter().map(|s| s.to_string()).collect();
        a.push(self.config.to_str().unwrap().into());
        a.extend(["--prefix".into(), self.prefix.clone()]);
        a.extend(extra.iter().map(|s| s.to_string()));
        a.extend([
            "--report".into(),
            self.dir.join(report).to_str().unwrap().into(),
        ]);
        a
    }

    /// A node's report, parsed (the world's stderr in the panic if it is missing).
    pub fn report(&self, name: &str) -> Value {
        let text = std::fs::read_to_string(self.dir.join(name))
            .unwrap_or_else(|e| panic!("{name}: {e}; world stderr: {}", self.stderr("world")));
        serde_json::from_str(&text).unwrap()
    }

    /// What node `node` wrote to stderr so far.
    pub fn stderr(&self, node: &str) -> String {
        std::fs::read_to_string(self.dir.join(format!("{node}.stderr"))).unwrap_or_default()
    }
}

impl Drop for System {
    fn drop(&mut self) {
        std::fs::remove_dir_all(&self.dir).ok();
    }
}

/// The Python of the independent test peers, checked to import `modules`
/// (`$DMPC_PYTHON`, else `<workspace>/.venv/bin/python`; skipped loudly without one, a
/// failure under CI).
pub fn python_with(modules: &[&str]) -> Option<PathBuf> {
    test_support::python_with(modules)
}

/// A Python peer's process: its stdout read as JSON lines by a thread, kept in order.
pub struct PyPeer {
    pub child: Child,
    pub lines: std::sync::Arc<std::sync::Mutex<Vec<Value>>>,
}

impl PyPeer {
    /// Starts `python script args` with a pipe on stdin (closing it stops the peer).
    pub fn spawn(python: &Path, script: &Path, args: &[String], stderr: &Path) -> PyPeer {
        let mut child = Command::new(python)
            .arg(script)
            .args(args)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(std::fs::File::create(stderr).unwrap())
            .spawn()
            .unwrap();
        let out = child.stdout.take().unwrap();
        let lines = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
        let sink = lines.clone();
        std::thread::spawn(move || {
            for line in BufReader::new(out).lines().map_while(Result::ok) {
                if let Ok(v) = serde_json::from_str::<Value>(&line) {
                    sink.lock().unwrap().push(v);
                }
            }
        });
        PyPeer { child, lines }
    }

    /// Waits up to `secs` for a line with `"kind": kind`.
    pub fn wait_for(&self, kind: &str, secs: f64) -> bool {
        let deadline = Instant::now() + Duration::from_secs_f64(secs);
        while Instant::now() < deadline {
            if self.of_kind(kind).next().is_some() {
                return true;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        false
    }

    /// The lines of one kind so far.
    pub fn of_kind(&self, kind: &str) -> std::vec::IntoIter<Value> {
        let lines = self.lines.lock().unwrap();
        lines
            .iter()
            .filter(|v| v["kind"] == kind)
            .cloned()
            .collect::<Vec<_>>()
            .into_iter()
    }
}

impl Drop for PyPeer {
    fn drop(&mut self) {
        drop(self.child.stdin.take());
        let deadline = Instant::now() + Duration::from_secs(3);
        while Instant::now() < deadline {
            if !matches!(self.child.try_wait(), Ok(None)) {
                return;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}
