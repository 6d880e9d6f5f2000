//! The Python interpreter of the independent test peers (Cyclone DDS, zenoh, rosbags).
//!
//! The candidate is `$DMPC_PYTHON` when set, else `<workspace>/.venv/bin/python` (the
//! virtual environment `scripts/setup.sh` makes at the repository's root); it is accepted
//! when `python -c "import m1, m2, …"` succeeds for the modules a test needs. Without one a
//! test skips, loudly; under CI (`CI` set) that is a failure, since `scripts/setup.sh`
//! installs the peers there.

use std::ffi::OsString;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

/// No usable Python at `python` for `modules`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MissingPython {
    /// The interpreter tried.
    pub python: PathBuf,
    /// The modules it had to import.
    pub modules: Vec<String>,
}

impl std::fmt::Display for MissingPython {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "no Python with {} at {} (run scripts/setup.sh, or set DMPC_PYTHON)",
            self.modules.join(", "),
            self.python.display()
        )
    }
}

impl std::error::Error for MissingPython {}

/// The workspace's root directory (the parent of this crate's directory).
#[must_use]
pub fn workspace_root() -> PathBuf {
    let here = Path::new(env!("CARGO_MANIFEST_DIR"));
    here.parent().unwrap_or(here).to_path_buf()
}

/// The interpreter to try: `dmpc_python` (the value of `$DMPC_PYTHON`) when given, else
/// `<workspace>/.venv/bin/python`.
#[must_use]
pub fn python_candidate(dmpc_python: Option<OsString>) -> PathBuf {
    dmpc_python.map_or_else(|| workspace_root().join(".venv/bin/python"), PathBuf::from)
}

/// The interpreter of [`python_candidate`]`($DMPC_PYTHON)` if it imports every module of
/// `modules` (dotted names allowed, e.g. `cyclonedds.domain`).
///
/// # Errors
/// [`MissingPython`] when it cannot be started or an import fails.
pub fn find_python(modules: &[&str]) -> Result<PathBuf, MissingPython> {
    python_importing(python_candidate(std::env::var_os("DMPC_PYTHON")), modules)
}

/// `python` if `python -c "import …"` succeeds for `modules`.
///
/// # Errors
/// [`MissingPython`] when it cannot be started or an import fails.
pub fn python_importing(python: PathBuf, modules: &[&str]) -> Result<PathBuf, MissingPython> {
    let mut command = Command::new(&python);
    command.arg("-c");
    if modules.is_empty() {
        command.arg("pass");
    } else {
        command.arg(format!("import {}", modules.join(", ")));
    }
    let ok = command
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    if ok {
        Ok(python)
    } else {
        Err(MissingPython {
            python,
            modules: modules.iter().map(ToString::to_string).collect(),
        })
    }
}

/// [`find_python`] for a test: `None` (the test then returns, skipped) after saying so on
/// the process's standard error (straight to it: the harness captures a passing test's
/// `eprintln!`, and a skip must be seen).
///
/// # Panics
/// Under CI (`CI` set), where a missing peer is a failure, not a skip.
#[must_use]
pub fn python_with(modules: &[&str]) -> Option<PathBuf> {
    match find_python(modules) {
        Ok(python) => Some(python),
        Err(missing) => {
            assert!(std::env::var_os("CI").is_none(), "{missing}");
            let _ = writeln!(std::io::stderr(), "SKIPPED (loudly): {missing}");
            None
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_root_holds_the_workspace_manifest() {
        let manifest = std::fs::read_to_string(workspace_root().join("Cargo.toml"));
        assert!(manifest.is_ok_and(|m| m.contains("[workspace]")));
    }

    #[test]
    fn dmpc_python_wins_else_the_workspace_venv() {
        assert_eq!(
            python_candidate(Some("/opt/py/bin/python3".into())),
            PathBuf::from("/opt/py/bin/python3")
        );
        assert_eq!(
            python_candidate(None),
            workspace_root().join(".venv").join("bin").join("python")
        );
    }

    #[test]
    fn an_interpreter_that_does_not_exist_is_missing() {
        let err = python_importing("/nonexistent/bin/python".into(), &["json"]);
        let missing = err.expect_err("no interpreter there");
        assert_eq!(missing.modules, ["json"]);
        assert_eq!(
            missing.to_string(),
            "no Python with json at /nonexistent/bin/python (run scripts/setup.sh, or set \
             DMPC_PYTHON)"
        );
    }

    /// With a system Python (any `python3` on `PATH`): the standard library imports, an
    /// absent module does not. Without one there is nothing to check against.
    #[test]
    fn imports_decide() {
        let Ok(python) = python_importing("python3".into(), &[]) else {
            let _ = writeln!(std::io::stderr(), "SKIPPED (loudly): no python3 on PATH");
            return;
        };
        assert_eq!(
            python_importing(python.clone(), &["json", "os.path"]),
            Ok(python.clone())
        );
        assert!(python_importing(python, &["json", "no_such_module_dmpc"]).is_err());
    }
}
