//! Small argument parsers shared by the subcommands.
//!
//! Every number accepts the Unicode minus sign (U+2212, "−") as well as the ASCII hyphen, so a
//! value copied from a paper, a web page or a PDF reads as typed.

use clem_geom::DVec3;

/// The Unicode minus sign, read as `-`.
const UNICODE_MINUS: char = '\u{2212}';

/// `text` with every Unicode minus replaced by the ASCII `-`, trimmed.
fn ascii_minus(text: &str) -> String {
    text.trim().replace(UNICODE_MINUS, "-")
}

/// Parses `X,Y,Z` (mm) into a vector, refusing non-finite values.
pub fn vec3(text: &str) -> Result<DVec3, String> {
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    if parts.len() != 3 {
        return Err(format!("expected X,Y,Z (three numbers), got '{text}'"));
    }
    let mut v = [0.0; 3];
    for (slot, part) in v.iter_mut().zip(&parts) {
        *slot = finite(part)?;
    }
    Ok(DVec3::from_array(v))
}

/// Parses `I,J` (grid indices).
pub fn pair(text: &str) -> Result<(usize, usize), String> {
    let (i, j) = text
        .split_once(',')
        .ok_or_else(|| format!("expected I,J (two indices), got '{text}'"))?;
    let index = |s: &str| {
        s.trim()
            .parse::<usize>()
            .map_err(|_| format!("'{s}' is not a non-negative integer index"))
    };
    Ok((index(i)?, index(j)?))
}

/// Parses a finite number (`-300` or `−300`).
pub fn finite(text: &str) -> Result<f64, String> {
    let v: f64 = ascii_minus(text)
        .parse()
        .map_err(|_| format!("'{text}' is not a number"))?;
    if v.is_finite() {
        Ok(v)
    } else {
        Err(format!("'{text}' is not a finite number"))
    }
}

/// Parses a finite number as `f32` (for the GPU-side options such as an opacity).
pub fn finite_f32(text: &str) -> Result<f32, String> {
    finite(text).map(|v| v as f32)
}

/// Parses a positive finite number.
pub fn positive(text: &str) -> Result<f64, String> {
    let v = finite(text)?;
    if v > 0.0 {
        Ok(v)
    } else {
        Err(format!("'{text}' must be greater than zero"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_and_refuses() {
        assert_eq!(vec3("1, 2.5,-3").unwrap(), DVec3::new(1.0, 2.5, -3.0));
        assert!(vec3("1,2").is_err());
        assert!(vec3("1,2,nan").is_err());
        assert!(vec3("1,2,inf").is_err());
        assert_eq!(pair("3,4").unwrap(), (3, 4));
        assert!(pair("3").is_err());
        assert!(pair("-1,2").is_err());
        assert!(positive("0").is_err());
        assert!(positive("-2").is_err());
        assert_eq!(positive("0.5").unwrap(), 0.5);
    }

    #[test]
    fn the_unicode_minus_reads_as_a_minus() {
        assert_eq!(finite("−300").unwrap(), -300.0);
        assert_eq!(
            vec3("−60,−130, 60").unwrap(),
            DVec3::new(-60.0, -130.0, 60.0)
        );
        assert!(positive("−2").is_err());
        assert_eq!(finite_f32("0.25").unwrap(), 0.25);
        assert!(finite("3−4").is_err());
    }
}
