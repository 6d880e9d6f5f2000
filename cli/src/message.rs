//! What an error message may echo of the input: [`shorten`] is applied to every message
//! the command line prints (its errors and clap's), so a value of megabytes read from a
//! file, or a number written with hundreds of digits, is cut to something a terminal can
//! show while the message still names the field and says how long the value was.

/// Longest run of non-blank characters echoed whole, bytes; longer runs keep their first
/// [`KEEP`] characters and their length.
pub const MAX_TOKEN: usize = 200;
/// Characters kept of a run cut at [`MAX_TOKEN`].
pub const KEEP: usize = 60;
/// Longest line echoed whole, bytes (after the runs are cut); a longer line keeps its
/// first `MAX_LINE` bytes (at a character boundary) and its length.
pub const MAX_LINE: usize = 4000;
/// A run of digits longer than this that is a number is written in scientific notation.
const LONG_NUMBER: usize = 24;

/// The message with its long numbers in scientific notation (`1e300` for the 301 digits
/// of Rust's `{}`), its runs of more than [`MAX_TOKEN`] non-blank bytes cut to their first
/// [`KEEP`] characters followed by `…(N bytes)`, and its lines of more than [`MAX_LINE`]
/// bytes cut the same way.
///
/// ```
/// use dmpc_cli::message::shorten;
/// let digits = format!("{}", 1e300);
/// assert_eq!(shorten(&format!("got {digits}, expected")), "got 1e300, expected");
/// let long = "x".repeat(10_000_000);
/// assert_eq!(shorten(&format!("got `{long}`")), format!("got `{}…(10000002 bytes)", "x".repeat(58)));
/// ```
#[must_use]
pub fn shorten(message: &str) -> String {
    message
        .split('\n')
        .map(|line| cut_line(&shorten_tokens(line)))
        .collect::<Vec<_>>()
        .join("\n")
}

/// Each run of non-blank characters of `line`, shortened.
fn shorten_tokens(line: &str) -> String {
    let mut out = String::with_capacity(line.len().min(MAX_LINE + 64));
    let mut rest = line;
    while !rest.is_empty() {
        let blank = rest.len() - rest.trim_start().len();
        out.push_str(&rest[..blank]);
        rest = &rest[blank..];
        let end = rest.find(char::is_whitespace).unwrap_or(rest.len());
        out.push_str(&shorten_token(&rest[..end]));
        rest = &rest[end..];
    }
    out
}

/// One run of non-blank characters: its long numbers rewritten, then cut if still long.
fn shorten_token(token: &str) -> String {
    let token = if token.len() > LONG_NUMBER {
        rewrite_numbers(token)
    } else {
        token.to_owned()
    };
    if token.len() <= MAX_TOKEN {
        return token;
    }
    let kept: String = token.chars().take(KEEP - 1).collect();
    format!("{kept}…({} bytes)", token.len())
}

/// The runs of `[0-9.eE+-]` in `token` longer than [`LONG_NUMBER`] that parse as a finite
/// number, in scientific notation.
fn rewrite_numbers(token: &str) -> String {
    let is_num = |c: char| c.is_ascii_digit() || matches!(c, '.' | 'e' | 'E' | '+' | '-');
    let mut out = String::with_capacity(token.len());
    let mut rest = token;
    while let Some(start) = rest.find(|c: char| c.is_ascii_digit()) {
        // A sign right before the digits belongs to the number.
        let start = if start > 0 && rest[..start].ends_with('-') {
            start - 1
        } else {
            start
        };
        out.push_str(&rest[..start]);
        rest = &rest[start..];
        let end = rest.find(|c: char| !is_num(c)).unwrap_or(rest.len());
        let run = &rest[..end];
        match run.parse::<f64>() {
            Ok(v) if run.len() > LONG_NUMBER && v.is_finite() => out.push_str(&format!("{v:e}")),
            _ => out.push_str(run),
        }
        rest = &rest[end..];
    }
    out.push_str(rest);
    out
}

/// `line` cut to [`MAX_LINE`] bytes (at a character boundary) with its length.
fn cut_line(line: &str) -> String {
    if line.len() <= MAX_LINE {
        return line.to_owned();
    }
    let mut end = MAX_LINE;
    while !line.is_char_boundary(end) {
        end -= 1;
    }
    format!("{}…({} bytes)", &line[..end], line.len())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn long_numbers_become_scientific_and_short_ones_stay() {
        let huge = format!("{}", -1e300);
        assert_eq!(huge.len(), 302);
        assert_eq!(
            shorten(&format!(
                "`platform.start`: ({huge}, 0.5) is outside the arena ±5"
            )),
            "`platform.start`: (-1e300, 0.5) is outside the arena ±5"
        );
        assert_eq!(
            shorten("must be in (0, 3600] s, got 10000000"),
            "must be in (0, 3600] s, got 10000000"
        );
        // A long run that is not one number (a hash, a version) is left to the token cut.
        let hash = "0123456789abcdef".repeat(4);
        assert_eq!(
            shorten(&format!("fingerprint {hash}")),
            format!("fingerprint {hash}")
        );
    }

    #[test]
    fn a_long_value_is_cut_with_its_length_and_the_rest_is_kept() {
        let value = "é".repeat(1000);
        let out = shorten(&format!(
            "instance field `format`: got \"{value}\"\nnext line"
        ));
        assert_eq!(
            out,
            format!(
                "instance field `format`: got \"{}…(2002 bytes)\nnext line",
                "é".repeat(58)
            )
        );
        let spaced = "ab ".repeat(10_000);
        let out = shorten(&spaced);
        assert!(
            out.ends_with("…(30000 bytes)"),
            "{}",
            &out[out.len() - 40..]
        );
        assert_eq!(out.len(), MAX_LINE + "…(30000 bytes)".len());
    }
}
