//! Where a stored record came from, and whether it may be counted.
//!
//! A record carries a [`Fingerprint`] of the configuration it ran: a 64-bit FNV-1a hash of
//! the program version, the canonical base configuration (its TOML, every key, as
//! [`TrialConfig::to_toml`] writes it) and any extra input (a GP model file's bytes). The
//! trial's own configuration is a function of the base and its key
//! ([`TrialKey::config`]), so the base's fingerprint names it. FNV-1a detects changes, it
//! does not resist forgery: it needs no dependency, and a record's keeper is not its
//! adversary. [`check_record`] says whether a record read from a file may be counted:
//! its key must be one of the experiment's, name the file, and its fingerprint be this
//! run's. [`config_differences`] names what two configurations disagree on.

use std::collections::BTreeMap;
use std::fmt;

use serde::{Deserialize, Serialize};

use super::{TrialKey, TrialRecord};
use crate::config::{ConfigError, TrialConfig};

/// The version of the program (the `dmpc` crate) that ran a record's trial.
pub const PROGRAM_VERSION: &str = env!("CARGO_PKG_VERSION");

/// A 64-bit FNV-1a hash of a configuration and the program version, written
/// `fnv1a64:` and 16 hex digits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub struct Fingerprint(u64);

const FNV_OFFSET: u64 = 0xcbf2_9ce4_8422_2325;
const FNV_PRIME: u64 = 0x0000_0100_0000_01b3;
const PREFIX: &str = "fnv1a64:";

/// FNV-1a: `h ← (h ⊕ byte) · 1099511628211 mod 2⁶⁴` from `h = 14695981039346656037`.
fn fnv1a(mut h: u64, bytes: &[u8]) -> u64 {
    for &b in bytes {
        h = (h ^ u64::from(b)).wrapping_mul(FNV_PRIME);
    }
    h
}

impl Fingerprint {
    /// The hash of `parts`, each preceded by its length (8 bytes, little-endian), so that
    /// moving bytes from one part to the next changes the hash.
    #[must_use]
    pub fn of_parts(parts: &[&[u8]]) -> Self {
        let h = parts.iter().fold(FNV_OFFSET, |h, p| {
            fnv1a(fnv1a(h, &(p.len() as u64).to_le_bytes()), p)
        });
        Self(h)
    }

    /// The fingerprint of a base configuration run by this program version, with
    /// `extra` inputs the configuration names but does not contain (a GP model file).
    ///
    /// # Errors
    /// [`ConfigError::Parse`] if the configuration cannot be written as TOML.
    pub fn of_config(config: &TrialConfig, extra: &[&[u8]]) -> Result<Self, ConfigError> {
        let toml = config.to_toml()?;
        let mut parts: Vec<&[u8]> = vec![b"dmpc", PROGRAM_VERSION.as_bytes(), toml.as_bytes()];
        parts.extend_from_slice(extra);
        Ok(Self::of_parts(&parts))
    }
}

impl fmt::Display for Fingerprint {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{PREFIX}{:016x}", self.0)
    }
}

impl From<Fingerprint> for String {
    fn from(f: Fingerprint) -> Self {
        f.to_string()
    }
}

impl TryFrom<String> for Fingerprint {
    type Error = String;
    fn try_from(s: String) -> Result<Self, Self::Error> {
        s.strip_prefix(PREFIX)
            .filter(|h| h.len() == 16)
            .and_then(|h| u64::from_str_radix(h, 16).ok())
            .map(Self)
            .ok_or_else(|| format!("fingerprint `{s}` is not `{PREFIX}` and 16 hex digits"))
    }
}

/// Why a stored record is not counted.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RecordError {
    /// The key names a start, condition or strategy its experiment does not have.
    #[error("record {file}: {field} {value} is not one of {experiment}'s")]
    KeyOutOfRange {
        /// The file's name.
        file: String,
        /// `start`, `point` or `strategy`.
        field: &'static str,
        /// The value found.
        value: String,
        /// The experiment named in the key.
        experiment: &'static str,
    },
    /// The key inside names another trial than the file's name (a copied or renamed
    /// record).
    #[error("record {file}: holds trial {inside}, not the trial its name says")]
    KeyMismatch {
        /// The file's name.
        file: String,
        /// The id of the key inside.
        inside: String,
    },
    /// The record ran another configuration or program version (or predates
    /// fingerprints).
    #[error("record {file}: ran configuration {found}, not this run's {expected}")]
    OtherConfiguration {
        /// The file's name.
        file: String,
        /// The record's fingerprint (`none` for a record without one).
        found: String,
        /// This run's.
        expected: Fingerprint,
    },
}

/// Checks a record read from the file `file_stem.json` against this run's fingerprint.
///
/// # Errors
/// [`RecordError::KeyOutOfRange`], then [`RecordError::KeyMismatch`], then
/// [`RecordError::OtherConfiguration`].
pub fn check_record(
    record: &TrialRecord,
    file_stem: &str,
    expected: Fingerprint,
) -> Result<(), RecordError> {
    let file = format!("{file_stem}.json");
    check_key(&record.key, &file)?;
    let inside = record.key.id();
    if inside != file_stem {
        return Err(RecordError::KeyMismatch { file, inside });
    }
    if record.fingerprint != Some(expected) {
        return Err(RecordError::OtherConfiguration {
            file,
            found: record
                .fingerprint
                .map_or_else(|| "none".into(), |f| f.to_string()),
            expected,
        });
    }
    Ok(())
}

fn check_key(k: &TrialKey, file: &str) -> Result<(), RecordError> {
    let e = k.experiment;
    let bad = |field, value: String| RecordError::KeyOutOfRange {
        file: file.into(),
        field,
        value,
        experiment: e.name(),
    };
    if !e.strategies().contains(&k.strategy) {
        return Err(bad("strategy", k.strategy.name().into()));
    }
    if k.point >= e.conditions().len() {
        return Err(bad("point", k.point.to_string()));
    }
    if k.start >= e.starts().len() {
        return Err(bad("start", k.start.to_string()));
    }
    Ok(())
}

/// One key on which two configurations disagree.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ConfigDifference {
    /// Dotted key, e.g. `channel.drop_probability`.
    pub key: String,
    /// Its value in the first configuration (`None`: absent).
    pub ours: Option<String>,
    /// Its value in the second.
    pub theirs: Option<String>,
}

impl fmt::Display for ConfigDifference {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let v = |x: &Option<String>| x.clone().unwrap_or_else(|| "absent".into());
        write!(
            f,
            "{} = {} against {}",
            self.key,
            v(&self.ours),
            v(&self.theirs)
        )
    }
}

fn flatten(prefix: &str, v: &toml::Value, out: &mut BTreeMap<String, String>) {
    match v {
        toml::Value::Table(t) => {
            for (k, x) in t {
                let key = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                flatten(&key, x, out);
            }
        }
        other => {
            out.insert(prefix.to_owned(), other.to_string());
        }
    }
}

/// The keys (dotted, every level) whose values differ between two TOML configurations,
/// in key order.
///
/// # Errors
/// [`ConfigError::Parse`] if either text is not TOML.
pub fn config_differences(ours: &str, theirs: &str) -> Result<Vec<ConfigDifference>, ConfigError> {
    let leaves = |text: &str| -> Result<BTreeMap<String, String>, ConfigError> {
        let table: toml::Table =
            toml::from_str(text).map_err(|e| ConfigError::Parse(e.to_string()))?;
        let mut out = BTreeMap::new();
        flatten("", &toml::Value::Table(table), &mut out);
        Ok(out)
    };
    let (a, b) = (leaves(ours)?, leaves(theirs)?);
    let mut keys: Vec<&String> = a.keys().chain(b.keys()).collect();
    keys.sort();
    keys.dedup();
    Ok(keys
        .into_iter()
        .filter(|k| a.get(*k) != b.get(*k))
        .map(|k| ConfigDifference {
            key: k.clone(),
            ours: a.get(k).cloned(),
            theirs: b.get(k).cloned(),
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::experiment::Experiment;
    use crate::strategy::Strategy;

    #[test]
    fn fnv1a_matches_the_published_test_vectors() {
        // From the FNV reference (isthe.com/chongo/tech/comp/fnv): FNV-1a 64.
        assert_eq!(fnv1a(FNV_OFFSET, b""), 0xcbf2_9ce4_8422_2325);
        assert_eq!(fnv1a(FNV_OFFSET, b"a"), 0xaf63_dc4c_8601_ec8c);
        assert_eq!(fnv1a(FNV_OFFSET, b"foobar"), 0x8594_4171_f739_67e8);
    }

    #[test]
    fn fingerprints_follow_the_configuration_and_round_trip() {
        let base = TrialConfig::default();
        let f = Fingerprint::of_config(&base, &[]).unwrap();
        assert_eq!(f, Fingerprint::of_config(&base.clone(), &[]).unwrap());
        let mut drop1 = base.clone();
        drop1.channel.drop_probability = 1.0;
        assert_ne!(f, Fingerprint::of_config(&drop1, &[]).unwrap());
        assert_ne!(f, Fingerprint::of_config(&base, &[b"model"]).unwrap());
        // Length prefixes: "ab" + "c" is not "a" + "bc".
        assert_ne!(
            Fingerprint::of_parts(&[b"ab", b"c"]),
            Fingerprint::of_parts(&[b"a", b"bc"])
        );
        let text = serde_json::to_string(&f).unwrap();
        assert!(
            text.starts_with("\"fnv1a64:") && text.len() == 2 + 8 + 16,
            "{text}"
        );
        assert_eq!(serde_json::from_str::<Fingerprint>(&text).unwrap(), f);
        assert!(serde_json::from_str::<Fingerprint>("\"fnv1a64:12\"").is_err());
        assert!(serde_json::from_str::<Fingerprint>("\"sha1:0123456789abcdef\"").is_err());
    }

    #[test]
    fn differences_name_every_changed_key() {
        let base = TrialConfig::default();
        let mut other = base.clone();
        other.channel.drop_probability = 1.0;
        other.platform.start[1] = -0.25;
        let d = config_differences(&other.to_toml().unwrap(), &base.to_toml().unwrap()).unwrap();
        let keys: Vec<&str> = d.iter().map(|x| x.key.as_str()).collect();
        assert_eq!(keys, ["channel.drop_probability", "platform.start"]);
        assert_eq!(
            d[0].to_string(),
            "channel.drop_probability = 1.0 against 0.0"
        );
        let d = config_differences("a = 1\n[b]\nc = 2\n", "a = 1\n").unwrap();
        assert_eq!(d[0].to_string(), "b.c = 2 against absent");
        assert!(config_differences("a = ", "").is_err());
    }

    fn record(key: TrialKey, fingerprint: Option<Fingerprint>) -> TrialRecord {
        let mut r = crate::experiment::tests::record(key.strategy, key.start, key.trial, 1.0, true);
        r.key = key;
        r.fingerprint = fingerprint;
        r
    }

    #[test]
    fn a_record_counts_only_under_its_own_name_and_configuration() {
        let f = Fingerprint::of_parts(&[b"this run"]);
        let key = TrialKey {
            experiment: Experiment::Exp2,
            strategy: Strategy::Cooperative,
            point: 0,
            start: 0,
            trial: 0,
            realism: Default::default(),
        };
        let r = record(key, Some(f));
        assert_eq!(check_record(&r, "exp2-cooperative-s0-t0", f), Ok(()));
        let e = check_record(&r, "exp2-proposed-s0-t0", f).unwrap_err();
        assert_eq!(
            e.to_string(),
            "record exp2-proposed-s0-t0.json: holds trial exp2-cooperative-s0-t0, not the trial its name says"
        );
        let other = Fingerprint::of_parts(&[b"another run"]);
        assert!(matches!(
            check_record(&r, "exp2-cooperative-s0-t0", other),
            Err(RecordError::OtherConfiguration { .. })
        ));
        let old = record(key, None);
        let e = check_record(&old, "exp2-cooperative-s0-t0", f).unwrap_err();
        assert!(e.to_string().contains("ran configuration none"), "{e}");
        // A key outside the experiment is refused before anything indexes with it.
        for (bad, field) in [
            (TrialKey { start: 6, ..key }, "start"),
            (TrialKey { point: 1, ..key }, "point"),
            (
                TrialKey {
                    strategy: Strategy::GpMean,
                    ..key
                },
                "strategy",
            ),
        ] {
            let r = TrialRecord {
                key: bad,
                ..r.clone()
            };
            let e = check_record(&r, &bad.id(), f).unwrap_err();
            assert!(
                matches!(&e, RecordError::KeyOutOfRange { field: x, .. } if *x == field),
                "{e}"
            );
        }
    }
}
