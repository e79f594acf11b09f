//! Durations as users type them: `10s`, `500ms`, `1.5s`, `2m`, `1h`, `250us`.

use std::fmt;

/// A duration in seconds parsed from text with a unit suffix.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Seconds(pub f64);

impl fmt::Display for Seconds {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} s", self.0)
    }
}

/// Parses `10s`, `500ms`, `1.5s`, `2m`, `1h`, `250us` (a bare number means seconds).
pub fn parse_duration(text: &str) -> Result<Seconds, String> {
    let t = text.trim();
    let split =
        t.find(|c: char| !(c.is_ascii_digit() || c == '.' || c == '-' || c == '+' || c == 'e' || c == 'E'));
    // Keep a trailing exponent-free unit: "1e3ms" is unusual; "2m" must not parse "m" as part of the number.
    let (num, unit) = match split {
        Some(i) => (&t[..i], t[i..].trim()),
        None => (t, "s"),
    };
    let value: f64 =
        num.parse().map_err(|_| format!("{text:?} is not a duration (examples: 10s, 500ms, 2m, 1h)"))?;
    let scale = match unit {
        "s" | "sec" => 1.0,
        "ms" => 1e-3,
        "us" | "µs" => 1e-6,
        "m" | "min" => 60.0,
        "h" => 3600.0,
        other => return Err(format!("{text:?}: unknown unit {other:?} (use us, ms, s, m or h)")),
    };
    let s = value * scale;
    if !s.is_finite() || s <= 0.0 {
        return Err(format!("{text:?}: a duration must be positive and finite"));
    }
    Ok(Seconds(s))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_the_usual_forms() {
        assert_eq!(parse_duration("10s").unwrap().0, 10.0);
        assert_eq!(parse_duration("500ms").unwrap().0, 0.5);
        assert_eq!(parse_duration("1.5s").unwrap().0, 1.5);
        assert_eq!(parse_duration("2m").unwrap().0, 120.0);
        assert_eq!(parse_duration("1h").unwrap().0, 3600.0);
        assert_eq!(parse_duration("250us").unwrap().0, 250e-6);
        assert_eq!(parse_duration("3").unwrap().0, 3.0);
    }

    #[test]
    fn rejects_nonsense() {
        assert!(parse_duration("-1s").is_err());
        assert!(parse_duration("0s").is_err());
        assert!(parse_duration("fast").is_err());
        assert!(parse_duration("10parsecs").is_err());
        assert!(parse_duration("nans").is_err());
    }
}
