//! Small helpers shared by the text-format parsers: reading a file as text, numbered
//! lines, numbers with a clear error, and number formatting that round-trips.

use crate::DataError;
use std::ops::RangeBounds;
use std::path::Path;

/// Reads a whole file as text. Bytes that are not UTF-8 become U+FFFD, so a binary file
/// fed to a text parser fails later with a line number instead of here without one.
pub(crate) fn read_text(path: &Path) -> Result<String, DataError> {
    let bytes = crate::bounded::read_limited(path, crate::bounded::MAX_TEXT_BYTES)?;
    Ok(match String::from_utf8(bytes) {
        Ok(s) => s,
        Err(e) => String::from_utf8_lossy(e.as_bytes()).into_owned(),
    })
}

/// The non-blank lines of `text`, trimmed (CRLF endings and trailing spaces removed), with
/// their 1-based line numbers.
pub(crate) fn content_lines(text: &str) -> impl Iterator<Item = (usize, &str)> {
    text.lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.trim()))
        .filter(|(_, l)| !l.is_empty())
}

/// The whitespace-separated fields of a content line, when their number is in `count`;
/// otherwise an error at `line` saying `problem(number of fields)`.
pub(crate) fn fields<'a>(
    content: &'a str,
    count: impl RangeBounds<usize>,
    path: &Path,
    line: usize,
    problem: impl FnOnce(usize) -> String,
) -> Result<Vec<&'a str>, DataError> {
    let tokens: Vec<&str> = content.split_whitespace().collect();
    if count.contains(&tokens.len()) {
        Ok(tokens)
    } else {
        Err(DataError::at_line(path, line, problem(tokens.len())))
    }
}

/// Parses one number token; `NaN` (any case) is accepted and returned as NaN, anything
/// else that is not a number is an error at `line` naming `what`.
pub(crate) fn parse_f64(
    token: &str,
    path: &Path,
    line: usize,
    what: &str,
) -> Result<f64, DataError> {
    token
        .parse::<f64>()
        .map_err(|_| DataError::at_line(path, line, format!("bad number {token:?} for {what}")))
}

/// Parses a non-negative integer token. Accepts an integral float (`"3.0"`), as the VMRD
/// reference code reads object indices through `float`.
pub(crate) fn parse_index(
    token: &str,
    path: &Path,
    line: usize,
    what: &str,
) -> Result<u32, DataError> {
    if let Ok(v) = token.parse::<u32>() {
        return Ok(v);
    }
    match token.parse::<f64>() {
        Ok(v) if v.is_finite() && v >= 0.0 && v.fract() == 0.0 && v <= f64::from(u32::MAX) => {
            Ok(v as u32)
        }
        _ => Err(DataError::at_line(
            path,
            line,
            format!("bad {what} {token:?}: expected a non-negative integer"),
        )),
    }
}

/// Formats a coordinate so that parsing it gives back exactly the same `f64` (Rust's
/// shortest round-trip representation; integral values print without a fraction).
pub(crate) fn fmt_num(v: f64) -> String {
    format!("{v}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lines_are_trimmed_and_numbered() {
        let text = "1 2 \r\n\r\n  3 4\r\n";
        let v: Vec<_> = content_lines(text).collect();
        assert_eq!(v, vec![(1, "1 2"), (3, "3 4")]);
    }

    #[test]
    fn fields_are_counted() {
        let p = Path::new("f.txt");
        let problem = |n: usize| format!("found {n} fields");
        assert_eq!(fields(" a  b ", 2..=2, p, 3, problem).unwrap(), ["a", "b"]);
        assert_eq!(fields("a b c", 2.., p, 3, problem).unwrap().len(), 3);
        let e = fields("a b c", 2..=2, p, 3, problem).unwrap_err();
        assert_eq!(e.line, Some(3));
        assert!(e.to_string().contains("found 3 fields"), "{e}");
        assert!(fields("a", 2.., p, 1, problem).is_err());
    }

    #[test]
    fn numbers_and_indices() {
        let p = Path::new("f.txt");
        assert!(parse_f64("NaN", p, 1, "x").unwrap().is_nan());
        assert_eq!(parse_f64("-2.5e1", p, 1, "x").unwrap(), -25.0);
        let e = parse_f64("1,5", p, 7, "x").unwrap_err();
        assert_eq!(e.line, Some(7));
        assert!(e.to_string().contains("\"1,5\""));
        assert_eq!(parse_index("3", p, 1, "i").unwrap(), 3);
        assert_eq!(parse_index("3.0", p, 1, "i").unwrap(), 3);
        assert!(parse_index("3.5", p, 1, "i").is_err());
        assert!(parse_index("-1", p, 1, "i").is_err());
        assert!(parse_index("NaN", p, 1, "i").is_err());
        for v in [0.1, 253.0, 319.7, -1e-300, 1.0 / 3.0] {
            assert_eq!(fmt_num(v).parse::<f64>().unwrap(), v);
        }
    }
}
