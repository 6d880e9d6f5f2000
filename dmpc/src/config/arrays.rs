//! Fixed-length arrays read whole, and the keys of a table that differ from another.
//!
//! serde reads a `[f64; N]` by taking its first `N` elements, and the `toml` reader does
//! not check that nothing follows, so `thrust_range = [2.0, 17.0, 99.0, "junk"]` would read
//! as `[2, 17]`. [`check_array_lengths`] compares every array of the text with the array
//! at the same path of the value read from it (written back as TOML): a variable-length
//! field reads back as long as it was written, a fixed-length one as long as its type
//! says, so any difference is an element the reader dropped. One check covers every
//! fixed-length field of every table, present and future, without an attribute per field.

use serde::Serialize;

use super::{ConfigError, invalid};

/// Checks that every array of `input` (the text as TOML) has as many elements as the
/// array at the same path of `read` (the value deserialised from it, written back), and
/// names the first that does not: `prefix` then the dotted path, e.g.
/// `multirotor.model.thrust_range`, "expected 2 elements, found 5".
///
/// A value that cannot be written back (a non-finite number in a field without a TOML
/// form) is not checked here; the caller's validation refuses it.
///
/// # Errors
/// [`ConfigError::Invalid`] naming the array, the expected and the found length.
pub fn check_array_lengths(
    input: &toml::Table,
    read: &impl Serialize,
    prefix: &str,
) -> Result<(), ConfigError> {
    let Ok(toml::Value::Table(back)) = toml::Value::try_from(read) else {
        return Ok(());
    };
    let mut path = prefix.to_owned();
    compare_tables(input, &back, &mut path)
}

fn compare_tables(
    input: &toml::Table,
    back: &toml::Table,
    path: &mut String,
) -> Result<(), ConfigError> {
    for (key, value) in input {
        if let Some(other) = back.get(key) {
            let len = path.len();
            if !path.is_empty() {
                path.push('.');
            }
            path.push_str(key);
            compare(value, other, path)?;
            path.truncate(len);
        }
    }
    Ok(())
}

fn compare(input: &toml::Value, back: &toml::Value, path: &mut String) -> Result<(), ConfigError> {
    match (input, back) {
        (toml::Value::Table(a), toml::Value::Table(b)) => compare_tables(a, b, path),
        (toml::Value::Array(a), toml::Value::Array(b)) => {
            if a.len() != b.len() {
                return Err(invalid(
                    path,
                    format!(
                        "a fixed-length array: expected {} elements, found {}",
                        b.len(),
                        a.len()
                    ),
                ));
            }
            for (i, (x, y)) in a.iter().zip(b).enumerate() {
                let len = path.len();
                path.push_str(&format!("[{i}]"));
                compare(x, y, path)?;
                path.truncate(len);
            }
            Ok(())
        }
        _ => Ok(()),
    }
}

/// The dotted path (under `prefix`) of the first leaf where `a` differs from `b`, both
/// written as TOML, in key order; `None` when they are equal or cannot be written.
///
/// ```
/// use dmpc::config::{UsvCarrierConfig, first_difference};
/// let mut usv = UsvCarrierConfig::default();
/// assert_eq!(first_difference(&usv, &UsvCarrierConfig::default(), "platform.usv"), None);
/// usv.model.mass_kg = 70.0;
/// assert_eq!(
///     first_difference(&usv, &UsvCarrierConfig::default(), "platform.usv").as_deref(),
///     Some("platform.usv.model.mass_kg")
/// );
/// ```
#[must_use]
pub fn first_difference(a: &impl Serialize, b: &impl Serialize, prefix: &str) -> Option<String> {
    let a = toml::Value::try_from(a).ok()?;
    let b = toml::Value::try_from(b).ok()?;
    let mut path = prefix.to_owned();
    differ(&a, &b, &mut path).then_some(path)
}

/// Whether `a` and `b` differ; if so `path` is left at the first differing leaf.
fn differ(a: &toml::Value, b: &toml::Value, path: &mut String) -> bool {
    let (toml::Value::Table(ta), toml::Value::Table(tb)) = (a, b) else {
        return a != b;
    };
    let mut keys: Vec<&String> = ta.keys().chain(tb.keys()).collect();
    keys.sort();
    keys.dedup();
    for key in keys {
        let len = path.len();
        if !path.is_empty() {
            path.push('.');
        }
        path.push_str(key);
        let same = match (ta.get(key), tb.get(key)) {
            (Some(x), Some(y)) => !differ(x, y, path),
            _ => false,
        };
        if !same {
            return true;
        }
        path.truncate(len);
    }
    false
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, Default, Serialize, serde::Deserialize)]
    #[serde(default)]
    struct Inner {
        pair: [f64; 2],
        list: Vec<[f64; 2]>,
    }

    #[derive(Debug, Default, Serialize, serde::Deserialize)]
    #[serde(default)]
    struct Outer {
        inner: Inner,
        triple: [u32; 3],
    }

    fn check(text: &str) -> Result<(), String> {
        let input: toml::Table = toml::from_str(text).map_err(|e| e.to_string())?;
        let read: Outer = toml::from_str(text).map_err(|e| e.to_string())?;
        check_array_lengths(&input, &read, "").map_err(|e| e.to_string())
    }

    #[test]
    fn extra_elements_are_named_with_both_lengths() {
        assert_eq!(
            check("triple = [1, 2, 3]\n[inner]\npair = [1.0, 2.0]\n"),
            Ok(())
        );
        assert_eq!(
            check("[inner]\npair = [2.0, 17.0, 99.0, \"junk\", [1, 2]]\n"),
            Err("configuration field `inner.pair`: a fixed-length array: expected 2 elements, found 5".into())
        );
        assert_eq!(
            check("triple = [1, 2, 3, 4]\n"),
            Err(
                "configuration field `triple`: a fixed-length array: expected 3 elements, found 4"
                    .into()
            )
        );
        // Inside a variable-length list, each element is checked.
        assert_eq!(
            check("[inner]\nlist = [[1.0, 2.0], [3.0, 4.0, 5.0]]\n"),
            Err("configuration field `inner.list[1]`: a fixed-length array: expected 2 elements, found 3".into())
        );
        assert_eq!(check("[inner]\nlist = [[1.0, 2.0], [3.0, 4.0]]\n"), Ok(()));
    }

    #[test]
    fn the_first_difference_is_the_first_leaf_in_key_order() {
        let a = Outer::default();
        let mut b = Outer::default();
        assert_eq!(first_difference(&a, &b, "x"), None);
        b.triple[2] = 7;
        b.inner.pair[1] = 1.0;
        assert_eq!(
            first_difference(&a, &b, "x").as_deref(),
            Some("x.inner.pair")
        );
        b.inner.pair[1] = 0.0;
        assert_eq!(first_difference(&a, &b, "").as_deref(), Some("triple"));
    }
}
