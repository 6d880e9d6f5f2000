//! A recorded deck motion to replay: a CSV file of a real vessel's
//! motion with the header `time_s,roll_deg,pitch_deg,heave_m` (any order; extra columns
//! are ignored), one row per sample, time strictly increasing. Played by linear
//! interpolation between rows, its rates the slopes of the segments; before the first row
//! and after the last the record holds its end values (rates zero).
//!
//! Everything in the file is checked before use: at most [`MAX_ROWS`] rows, finite values,
//! angles within ±90°, heave within ±20 m, times strictly increasing and spanning at most
//! a day.

use std::path::Path;

use super::SeaError;
use super::vessel::DeckMotion;

/// The most rows a record may have.
pub const MAX_ROWS: usize = 1_000_000;
/// The largest file read, bytes: 64 MB, about [`MAX_ROWS`] rows of 64 bytes. An hour
/// recorded at 50 Hz (`run --deck-csv`) is 180,000 rows, about 7 MB.
pub const MAX_BYTES: u64 = 64_000_000;

/// A recorded deck motion: times, roll, pitch (rad) and heave (m).
#[derive(Debug, Clone, PartialEq)]
pub struct DeckRecord {
    times_secs: Vec<f64>,
    roll_rad: Vec<f64>,
    pitch_rad: Vec<f64>,
    heave_m: Vec<f64>,
}

impl DeckRecord {
    /// Builds a record from its columns (the same checks as a file's).
    ///
    /// # Errors
    /// [`SeaError::Invalid`] naming the column and the row.
    pub fn new(
        times_secs: Vec<f64>,
        roll_rad: Vec<f64>,
        pitch_rad: Vec<f64>,
        heave_m: Vec<f64>,
    ) -> Result<Self, SeaError> {
        let n = times_secs.len();
        if !(2..=MAX_ROWS).contains(&n) {
            return Err(SeaError::Invalid(format!(
                "deck record: needs 2 to {MAX_ROWS} rows, has {n}"
            )));
        }
        if roll_rad.len() != n || pitch_rad.len() != n || heave_m.len() != n {
            return Err(SeaError::Invalid(
                "deck record: columns of different lengths".into(),
            ));
        }
        for i in 0..n {
            let previous = i.checked_sub(1).map(|j| times_secs[j]);
            check_row(
                previous,
                times_secs[i],
                roll_rad[i],
                pitch_rad[i],
                heave_m[i],
            )
            .map_err(|why| SeaError::Invalid(format!("deck record, row {}: {why}", i + 1)))?;
        }
        check_span(times_secs[0], times_secs[n - 1]).map_err(SeaError::Invalid)?;
        Ok(Self {
            times_secs,
            roll_rad,
            pitch_rad,
            heave_m,
        })
    }

    /// Reads a CSV record (see the module's doc).
    ///
    /// # Errors
    /// [`SeaError::Read`] (unreadable, or more than [`MAX_BYTES`] of it, a stream such as
    /// `/dev/zero` included), or [`SeaError::Record`] naming the line and the column.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, SeaError> {
        let path = path.as_ref();
        let name = path.display().to_string();
        let text = gp::read_text_bounded(path, MAX_BYTES, "deck record").map_err(SeaError::Read)?;
        Self::parse(&text).map_err(|(line, why)| SeaError::Record {
            path: name,
            line,
            why,
        })
    }

    /// Parses CSV text; an error is `(line, why)`.
    fn parse(text: &str) -> Result<Self, (usize, String)> {
        let mut lines = text
            .lines()
            .enumerate()
            .filter(|(_, l)| !l.trim().is_empty());
        let (_, header) = lines.next().ok_or((1, "empty file".to_owned()))?;
        let names: Vec<&str> = header.split(',').map(str::trim).collect();
        let col = |want: &str| {
            names.iter().position(|n| *n == want).ok_or((
                1,
                format!(
                    "the header has no column {want} (needs time_s,roll_deg,pitch_deg,heave_m)"
                ),
            ))
        };
        let idx = [
            col("time_s")?,
            col("roll_deg")?,
            col("pitch_deg")?,
            col("heave_m")?,
        ];
        let mut cols: [Vec<f64>; 4] = Default::default();
        let mut last_line = 1;
        for (i, line) in lines {
            let line_no = i + 1;
            if cols[0].len() >= MAX_ROWS {
                return Err((line_no, format!("more than {MAX_ROWS} rows")));
            }
            let fields: Vec<&str> = line.split(',').map(str::trim).collect();
            let mut row = [0.0_f64; 4];
            for (v, &j) in row.iter_mut().zip(&idx) {
                let raw = fields
                    .get(j)
                    .ok_or((line_no, format!("missing column {}", names[j])))?;
                *v = raw
                    .parse()
                    .map_err(|_| (line_no, format!("{}: not a number: {raw:?}", names[j])))?;
            }
            let [t, roll_deg, pitch_deg, heave] = row;
            let (roll, pitch) = (roll_deg.to_radians(), pitch_deg.to_radians());
            check_row(cols[0].last().copied(), t, roll, pitch, heave)
                .map_err(|why| (line_no, why))?;
            for (c, v) in cols.iter_mut().zip([t, roll, pitch, heave]) {
                c.push(v);
            }
            last_line = line_no;
        }
        let [t, roll, pitch, heave] = cols;
        let n = t.len();
        if n < 2 {
            return Err((last_line, format!("needs at least 2 rows, has {n}")));
        }
        check_span(t[0], t[n - 1]).map_err(|why| (last_line, why))?;
        Self::new(t, roll, pitch, heave).map_err(|e| (last_line, e.to_string()))
    }

    /// The record's time span `[first, last]`, s.
    #[must_use]
    pub fn span_secs(&self) -> [f64; 2] {
        [
            self.times_secs[0],
            self.times_secs[self.times_secs.len() - 1],
        ]
    }

    /// Number of rows.
    #[must_use]
    pub fn len(&self) -> usize {
        self.times_secs.len()
    }

    /// Never: a record has at least two rows.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        false
    }

    /// The largest `|heave|` in the record, m (linear interpolation never exceeds it).
    #[must_use]
    pub fn max_abs_heave_m(&self) -> f64 {
        self.heave_m.iter().fold(0.0, |m, h| m.max(h.abs()))
    }

    /// The deck's motion at record time `t_secs` (linear interpolation; the ends held).
    #[must_use]
    pub fn motion_at(&self, t_secs: f64) -> DeckMotion {
        let t = &self.times_secs;
        let n = t.len();
        if t_secs.is_nan() || t_secs <= t[0] {
            return self.hold(0);
        }
        if t_secs >= t[n - 1] {
            return self.hold(n - 1);
        }
        let i = t.partition_point(|&x| x <= t_secs) - 1;
        let dt = t[i + 1] - t[i];
        let w = (t_secs - t[i]) / dt;
        let lerp = |v: &[f64]| v[i] + w * (v[i + 1] - v[i]);
        let slope = |v: &[f64]| (v[i + 1] - v[i]) / dt;
        DeckMotion {
            heave_m: lerp(&self.heave_m),
            roll_rad: lerp(&self.roll_rad),
            pitch_rad: lerp(&self.pitch_rad),
            heave_rate_m_s: slope(&self.heave_m),
            roll_rate_rad_s: slope(&self.roll_rad),
            pitch_rate_rad_s: slope(&self.pitch_rad),
        }
    }

    fn hold(&self, i: usize) -> DeckMotion {
        DeckMotion {
            heave_m: self.heave_m[i],
            roll_rad: self.roll_rad[i],
            pitch_rad: self.pitch_rad[i],
            ..DeckMotion::default()
        }
    }

    /// The mean over the rows of `φ_tilt² = arccos(cos α cos β)²`, rad².
    #[must_use]
    pub fn mean_tilt_sq(&self) -> f64 {
        let sum: f64 = (0..self.len())
            .map(|i| {
                (self.pitch_rad[i].cos() * self.roll_rad[i].cos())
                    .clamp(-1.0, 1.0)
                    .acos()
                    .powi(2)
            })
            .sum();
        sum / self.len() as f64
    }

    /// The mean over the record's segments of the squared heave rate, (m/s)².
    #[must_use]
    pub fn mean_heave_rate_sq(&self) -> f64 {
        let n = self.len();
        let sum: f64 = (1..n)
            .map(|i| {
                ((self.heave_m[i] - self.heave_m[i - 1])
                    / (self.times_secs[i] - self.times_secs[i - 1]))
                    .powi(2)
            })
            .sum();
        sum / (n - 1) as f64
    }

    /// The record as CSV text (the format [`DeckRecord::load`] reads).
    #[must_use]
    pub fn to_csv(&self) -> String {
        let mut s = String::from("time_s,roll_deg,pitch_deg,heave_m\n");
        for i in 0..self.len() {
            s.push_str(&format!(
                "{},{},{},{}\n",
                self.times_secs[i],
                self.roll_rad[i].to_degrees(),
                self.pitch_rad[i].to_degrees(),
                self.heave_m[i]
            ));
        }
        s
    }
}

/// Why a row is not a deck sample: a time that is not finite or not after the
/// `previous` row's, an angle (rad) not within ±90°, a heave not within ±20 m.
fn check_row(
    previous: Option<f64>,
    t: f64,
    roll: f64,
    pitch: f64,
    heave: f64,
) -> Result<(), String> {
    let limit = std::f64::consts::FRAC_PI_2;
    if !t.is_finite() {
        return Err("time_s is not finite".into());
    }
    if let Some(p) = previous
        && t <= p
    {
        return Err(format!("time_s must increase strictly ({t} after {p})"));
    }
    for (name, v) in [("roll_deg", roll), ("pitch_deg", pitch)] {
        if !(v.is_finite() && v.abs() <= limit) {
            return Err(format!("{name} must be finite and within ±90°"));
        }
    }
    if !(heave.is_finite() && heave.abs() <= 20.0) {
        return Err("heave_m must be finite and within ±20 m".into());
    }
    Ok(())
}

/// A record spans at most a day.
fn check_span(first: f64, last: f64) -> Result<(), String> {
    if last - first > 86_400.0 {
        return Err(format!("spans {} s, more than a day", last - first));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_endless_record_is_refused_at_its_limit_and_a_missing_one_names_the_os_error_once() {
        let e = DeckRecord::load("/dev/zero").unwrap_err();
        assert_eq!(
            e.to_string(),
            "the deck record /dev/zero is larger than the limit of 64.0 MB (64000000 bytes) for this kind of file; reading stopped there (is it the right file?)"
        );
        let e = DeckRecord::load("/nonexistent/deck.csv").unwrap_err();
        assert_eq!(
            e.to_string(),
            "cannot read the deck record /nonexistent/deck.csv: No such file or directory (os error 2)"
        );
        assert!(std::error::Error::source(&e).is_none());
    }

    #[test]
    fn a_record_round_trips_and_interpolates() {
        let text = "pitch_deg,time_s,heave_m,roll_deg,extra\n2,0,0.1,-4,x\n4,0.5,0.3,0,y\n\n0,1.5,-0.1,6,z\n";
        let r = DeckRecord::parse(text).unwrap();
        assert_eq!(r.len(), 3);
        let m = r.motion_at(0.25);
        assert!((m.pitch_rad - 3f64.to_radians()).abs() < 1e-12);
        assert!((m.roll_rad + 2f64.to_radians()).abs() < 1e-12);
        assert!((m.heave_m - 0.2).abs() < 1e-12);
        assert!((m.heave_rate_m_s - 0.4).abs() < 1e-12);
        assert!((m.roll_rate_rad_s - 8f64.to_radians()).abs() < 1e-12);
        // Ends held.
        assert!((r.motion_at(-3.0).heave_m - 0.1).abs() < 1e-15);
        assert!((r.motion_at(9.0).roll_rad - 6f64.to_radians()).abs() < 1e-15);
        assert!(r.motion_at(9.0).roll_rate_rad_s.abs() < 1e-15);
        let again = DeckRecord::parse(&r.to_csv()).unwrap();
        for t in [0.1, 0.7, 1.2] {
            assert!((again.motion_at(t).pitch_rad - r.motion_at(t).pitch_rad).abs() < 1e-12);
        }
    }

    #[test]
    fn bad_records_name_the_line_and_the_column() {
        let cases = [
            ("", "empty"),
            ("time_s,roll_deg,pitch_deg\n0,1,2\n", "heave_m"),
            (
                "time_s,roll_deg,pitch_deg,heave_m\n0,1,2,0\n1,x,2,0\n",
                "roll_deg: not a number",
            ),
            (
                "time_s,roll_deg,pitch_deg,heave_m\n0,1,2,0\n0,1,2,0\n",
                "increase",
            ),
            (
                "time_s,roll_deg,pitch_deg,heave_m\n0,1,2,0\n1,1,95,0\n",
                "pitch_deg",
            ),
            (
                "time_s,roll_deg,pitch_deg,heave_m\n0,1,2,0\n1,1,NaN,0\n",
                "pitch_deg",
            ),
            ("time_s,roll_deg,pitch_deg,heave_m\n0,1,2,0\n", "at least 2"),
            (
                "time_s,roll_deg,pitch_deg,heave_m\n0,1,2,0\n1,1\n",
                "missing column",
            ),
        ];
        for (text, want) in cases {
            let (_, why) = DeckRecord::parse(text).unwrap_err();
            assert!(why.contains(want), "{text:?}: {why}");
        }
        // The line is the file's (1-based, blank lines counted), never 0.
        let h = "time_s,roll_deg,pitch_deg,heave_m\n";
        for (body, line, want) in [
            (
                "0,1,2,0\n\n1,1,95,0\n",
                4,
                "pitch_deg must be finite and within ±90°",
            ),
            (
                "0,1,2,0\n1,1,2,0\n1,1,2,0\n",
                4,
                "time_s must increase strictly (1 after 1)",
            ),
            (
                "0,1,2,0\n1,1,2,25\n",
                3,
                "heave_m must be finite and within ±20 m",
            ),
            ("0,1,2,0\n", 2, "needs at least 2 rows, has 1"),
            (
                "0,1,2,0\n90000,1,2,0\n",
                3,
                "spans 90000 s, more than a day",
            ),
        ] {
            assert_eq!(
                DeckRecord::parse(&format!("{h}{body}")).unwrap_err(),
                (line, want.to_owned()),
                "{body:?}"
            );
        }
        let e = DeckRecord::load("/nonexistent/deck.csv")
            .unwrap_err()
            .to_string();
        assert!(e.contains("/nonexistent/deck.csv"), "{e}");
    }
}
