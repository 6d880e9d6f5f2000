//! The output directory of `experiment` as a store of trial records:
//! one process at a time (`DIR/.lock`), one configuration per directory (`DIR/config.toml`
//! and its fingerprint in `DIR/manifest.json`), and only records that name their own file
//! and carry this run's fingerprint are counted.

use std::fs::File;
use std::io::{Read as _, Write as _};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use anyhow::{Context, Result, bail};
use dmpc::TrialConfig;
use dmpc::experiment::{
    Fingerprint, PROGRAM_VERSION, RecordError, TrialKey, TrialRecord, check_record,
    config_differences,
};
use serde::{Deserialize, Serialize};

/// What `DIR/manifest.json` holds: the fingerprint of the directory's configuration
/// (`DIR/config.toml`) and the program version that made it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Manifest {
    fingerprint: Fingerprint,
    version: String,
    /// The fingerprint of the GP model file the configuration names, if any.
    #[serde(default)]
    gp_model: Option<Fingerprint>,
}

/// An exclusive lock on `DIR/.lock` (an advisory `flock`, released by the OS when the
/// process ends however it ends, so a crashed run leaves no stale lock).
#[derive(Debug)]
pub struct DirLock {
    _file: File,
}

impl DirLock {
    /// Takes the lock of `dir`, writing this process's id into the file.
    ///
    /// # Errors
    /// Another process holds it (naming its pid), or the file cannot be opened.
    pub fn acquire(dir: &Path) -> Result<Self> {
        let path = dir.join(".lock");
        let mut file = File::options()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .with_context(|| format!("opening {}", path.display()))?;
        match file.try_lock() {
            Ok(()) => {}
            Err(std::fs::TryLockError::WouldBlock) => {
                // The holder's pid (a line of a few bytes); a larger file is not ours.
                let mut holder = String::new();
                let _ = (&mut file).take(64).read_to_string(&mut holder);
                let holder = match holder.trim() {
                    "" => "another process".to_string(),
                    pid => format!("process {pid}"),
                };
                bail!(
                    "{} is in use by {holder} (another `dmpc-cli experiment` on this directory, lock {}); wait for it to finish or use another --out",
                    dir.display(),
                    path.display()
                );
            }
            Err(std::fs::TryLockError::Error(e)) if e.kind() == std::io::ErrorKind::Unsupported => {
                eprintln!(
                    "warning: {} cannot be locked on this file system; make sure no other `dmpc-cli experiment` writes to {}",
                    path.display(),
                    dir.display()
                );
            }
            Err(std::fs::TryLockError::Error(e)) => {
                return Err(e).with_context(|| format!("locking {}", path.display()));
            }
        }
        file.set_len(0)
            .and_then(|()| file.write_all(format!("{}\n", std::process::id()).as_bytes()))
            .with_context(|| format!("writing {}", path.display()))?;
        Ok(Self { _file: file })
    }
}

/// The locked output directory of one configuration.
#[derive(Debug)]
pub struct Store {
    dir: PathBuf,
    fingerprint: Fingerprint,
    _lock: DirLock,
}

/// Writes `text` to `path` through a temporary file of a name no other writer uses
/// (pid and a counter), then renames it: a reader never sees half a file.
fn write_atomically(path: &Path, text: &str) -> Result<()> {
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    let name = path
        .file_name()
        .map_or_else(Default::default, |s| s.to_string_lossy());
    let tmp = path.with_file_name(format!(".{name}.{}.{n}.tmp", std::process::id()));
    std::fs::write(&tmp, text).with_context(|| format!("writing {}", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("writing {}", path.display()))
}

fn gp_model_fingerprint(base: &TrialConfig) -> Option<Fingerprint> {
    let bytes = gp::read_bounded(
        base.gp.model.as_ref()?,
        gp::MAX_MODEL_FILE_BYTES,
        "GP model file",
    )
    .ok()?;
    Some(Fingerprint::of_parts(&[&bytes]))
}

impl Store {
    /// Opens (creating) `dir` for `base`: takes the lock, then compares the directory's
    /// configuration with `base`. A directory of another configuration or program version
    /// is an error naming the differing keys, unless `force_rerun`: then it becomes
    /// `base`'s and the old records are no longer counted.
    ///
    /// # Errors
    /// An uncreatable directory, a held lock, another configuration.
    pub fn open(dir: &Path, base: &TrialConfig, force_rerun: bool) -> Result<Self> {
        std::fs::create_dir_all(dir.join("trials"))
            .with_context(|| format!("creating {}", dir.display()))?;
        let lock = DirLock::acquire(dir)?;
        let gp_model = gp_model_fingerprint(base);
        let gp_text = gp_model.map(String::from).unwrap_or_default();
        let fingerprint = Fingerprint::of_config(base, &[gp_text.as_bytes()])?;
        let ours = Manifest {
            fingerprint,
            version: PROGRAM_VERSION.into(),
            gp_model,
        };
        let toml = base.to_toml()?;
        let manifest = dir.join("manifest.json");
        if manifest.exists() {
            let text = crate::files::read_text(
                &manifest,
                crate::files::RESULT_BYTES,
                "experiment manifest",
            )?;
            let theirs: Manifest = serde_json::from_str(&text)
                .with_context(|| format!("reading {}", manifest.display()))?;
            if theirs.fingerprint != fingerprint {
                let why = differences(dir, &ours, &theirs, &toml);
                if !force_rerun {
                    bail!(
                        "{} holds the results of another configuration ({}); use another --out directory, or --force-rerun to rerun every trial here under this one",
                        dir.display(),
                        why
                    );
                }
                eprintln!(
                    "warning: {} held another configuration ({why}); --force-rerun: its records are not counted and are overwritten as their trials rerun",
                    dir.display()
                );
            }
        }
        write_atomically(&dir.join("config.toml"), &toml)?;
        write_atomically(&manifest, &serde_json::to_string_pretty(&ours)?)?;
        Ok(Self {
            dir: dir.to_path_buf(),
            fingerprint,
            _lock: lock,
        })
    }

    fn path(&self, key: &TrialKey) -> PathBuf {
        self.dir.join("trials").join(format!("{}.json", key.id()))
    }

    /// The record of `key`, if its file holds a readable record that
    /// [`check_record`] accepts; a refused record is reported through `refused`.
    pub fn load(&self, key: &TrialKey, refused: &mut Vec<RecordError>) -> Option<TrialRecord> {
        self.load_path(&self.path(key), refused)
    }

    fn load_path(&self, path: &Path, refused: &mut Vec<RecordError>) -> Option<TrialRecord> {
        let text =
            crate::files::read_text(path, crate::files::RESULT_BYTES, "trial record").ok()?;
        let record: TrialRecord = serde_json::from_str(&text).ok()?;
        let stem = path.file_stem()?.to_string_lossy();
        match check_record(&record, &stem, self.fingerprint) {
            Ok(()) => Some(record),
            Err(e) => {
                refused.push(e);
                None
            }
        }
    }

    /// Every counted record in `DIR/trials` whose file stem is `wanted`, in a stable
    /// order (by file name); unreadable files are skipped (a half-written record never has
    /// the final name).
    pub fn load_all(
        &self,
        wanted: impl Fn(&str) -> bool,
        refused: &mut Vec<RecordError>,
    ) -> Vec<TrialRecord> {
        let Ok(dir) = std::fs::read_dir(self.dir.join("trials")) else {
            return Vec::new();
        };
        let mut paths: Vec<PathBuf> = dir
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "json"))
            .filter(|p| p.file_stem().is_some_and(|s| wanted(&s.to_string_lossy())))
            .collect();
        paths.sort();
        paths
            .iter()
            .filter_map(|p| self.load_path(p, refused))
            .collect()
    }

    /// Stores a trial's result with this run's fingerprint.
    ///
    /// # Errors
    /// A failed write.
    pub fn save(&self, key: TrialKey, result: dmpc::TrialResult) -> Result<()> {
        let record = TrialRecord {
            key,
            result,
            fingerprint: Some(self.fingerprint),
            version: Some(PROGRAM_VERSION.into()),
        };
        write_atomically(&self.path(&key), &serde_json::to_string_pretty(&record)?)
    }
}

/// What differs between this run's configuration and the directory's, in words.
fn differences(dir: &Path, ours: &Manifest, theirs: &Manifest, our_toml: &str) -> String {
    let mut why = Vec::new();
    if ours.version != theirs.version {
        why.push(format!(
            "program version {} here, {} there",
            ours.version, theirs.version
        ));
    }
    if ours.gp_model != theirs.gp_model {
        why.push("the GP model file's contents differ".into());
    }
    let config = dir.join("config.toml");
    match crate::files::read_text(&config, crate::files::CONFIG_BYTES, "configuration")
        .and_then(|t| Ok(config_differences(our_toml, &t)?))
    {
        Ok(d) if !d.is_empty() => {
            let keys: Vec<String> = d.iter().map(ToString::to_string).collect();
            why.push(format!(
                "here against {}: {}",
                config.display(),
                keys.join(", ")
            ));
        }
        Ok(_) => {}
        Err(e) => why.push(format!("{} unreadable: {e:#}", config.display())),
    }
    if why.is_empty() {
        why.push(format!(
            "fingerprint {} here, {} there",
            ours.fingerprint, theirs.fingerprint
        ));
    }
    why.join("; ")
}
