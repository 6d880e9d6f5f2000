//! JSON has no NaN: `serde_json` writes it as `null`. These adapters read `null` back as
//! NaN, so a result with "no touchdown" (NaN fields) survives a round trip.

use serde::{Deserialize, Deserializer, Serializer};

/// `f64` with `null` ↔ NaN.
pub mod f64_nan {
    use super::*;

    /// Writes NaN as `null`.
    ///
    /// # Errors
    /// The serializer's.
    pub fn serialize<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
        if v.is_finite() {
            s.serialize_f64(*v)
        } else {
            s.serialize_none()
        }
    }

    /// Reads `null` as NaN.
    ///
    /// # Errors
    /// The deserializer's.
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
    }
}

/// `[f64; N]` with `null` ↔ NaN per entry.
pub mod array_nan {
    use super::*;
    use serde::Serialize;

    /// Writes NaN entries as `null`.
    ///
    /// # Errors
    /// The serializer's.
    pub fn serialize<S: Serializer, const N: usize>(v: &[f64; N], s: S) -> Result<S::Ok, S::Error> {
        let o: Vec<Option<f64>> = v.iter().map(|x| x.is_finite().then_some(*x)).collect();
        o.serialize(s)
    }

    /// Reads `null` entries as NaN.
    ///
    /// # Errors
    /// The deserializer's, or a wrong length.
    pub fn deserialize<'de, D: Deserializer<'de>, const N: usize>(
        d: D,
    ) -> Result<[f64; N], D::Error> {
        let v = Vec::<Option<f64>>::deserialize(d)?;
        if v.len() != N {
            return Err(serde::de::Error::invalid_length(
                v.len(),
                &"an array of the right length",
            ));
        }
        let mut out = [f64::NAN; N];
        for (o, x) in out.iter_mut().zip(v) {
            *o = x.unwrap_or(f64::NAN);
        }
        Ok(out)
    }
}
