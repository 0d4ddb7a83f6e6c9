//! Measured deformation profiles as CSV: columns `r_mm` and `displacement_mm`.

use crate::IoError;
use crate::file::open_regular;
use std::path::Path;

/// Format name used in error messages.
const FORMAT: &str = "profile CSV";

/// Reads a profile CSV: a header naming the columns `r_mm` and `displacement_mm` (in any
/// order, other columns ignored), then one sample per row, in any order and of any sign.
/// Returns `(r_mm, displacement_mm)` pairs in file order. Refuses a missing column, a value
/// that is not a finite number (naming its line), a negative radius, and files with fewer
/// than two samples.
pub fn read_profile_csv(path: &Path) -> Result<Vec<(f64, f64)>, IoError> {
    let (file, len) = open_regular(path)?;
    let bad = |reason: String| IoError::parse(path, FORMAT, reason);
    if len == 0 {
        return Err(bad(
            "the file is empty; expected a header r_mm,displacement_mm and one sample per row"
                .to_string(),
        ));
    }
    let mut reader = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .comment(Some(b'#'))
        .from_reader(file);
    let header = reader
        .headers()
        .map_err(|e| IoError::parse_from(path, FORMAT, "cannot read the header", e))?
        .clone();
    let column = |name: &str| {
        header.iter().position(|h| h == name).ok_or_else(|| {
            bad(format!(
                "no column '{name}' in the header (expected r_mm,displacement_mm)"
            ))
        })
    };
    let (ir, id) = (column("r_mm")?, column("displacement_mm")?);
    let mut samples = Vec::new();
    for record in reader.records() {
        let record = record.map_err(|e| IoError::parse_from(path, FORMAT, "", e))?;
        let line = record.position().map_or(0, |p| p.line());
        let number = |i: usize, name: &str| -> Result<f64, IoError> {
            let text = record.get(i).unwrap_or_default();
            match text.parse::<f64>() {
                Ok(v) if v.is_finite() => Ok(v),
                _ => Err(bad(format!(
                    "line {line}: {name} '{text}' is not a finite number"
                ))),
            }
        };
        let (r, d) = (number(ir, "r_mm")?, number(id, "displacement_mm")?);
        if r < 0.0 {
            return Err(bad(format!("line {line}: r_mm {r} is negative")));
        }
        samples.push((r, d));
    }
    if samples.len() < 2 {
        return Err(bad(format!(
            "{} sample{}; a profile needs at least two rows",
            samples.len(),
            if samples.len() == 1 { "" } else { "s" }
        )));
    }
    Ok(samples)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(dir: &Path, name: &str, text: &str) -> std::path::PathBuf {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p
    }

    #[test]
    fn reads_any_column_order() {
        let dir = tempfile::tempdir().unwrap();
        let p = write(
            dir.path(),
            "p.csv",
            "displacement_mm, note, r_mm\n-2.0,a,0\n# a comment\n-1.0,b,1.5\n-0.5,c,3\n",
        );
        assert_eq!(
            read_profile_csv(&p).unwrap(),
            vec![(0.0, -2.0), (1.5, -1.0), (3.0, -0.5)]
        );
    }

    #[test]
    fn refuses_bad_files() {
        let dir = tempfile::tempdir().unwrap();
        let cases = [
            ("empty.csv", "", "the file is empty"),
            ("header_only.csv", "r_mm,displacement_mm\n", "0 samples"),
            ("one.csv", "r_mm,displacement_mm\n0,1\n", "1 sample;"),
            ("nocol.csv", "r_mm,disp\n0,1\n1,2\n", "displacement_mm"),
            ("nan.csv", "r_mm,displacement_mm\n0,1\n1,NaN\n", "line 3"),
            ("text.csv", "r_mm,displacement_mm\n0,1\nx,2\n", "'x'"),
            ("neg.csv", "r_mm,displacement_mm\n0,1\n-1,2\n", "negative"),
            ("short.csv", "r_mm,displacement_mm\n0,1\n1\n", "short.csv"),
        ];
        for (name, text, needle) in cases {
            let p = write(dir.path(), name, text);
            let e = read_profile_csv(&p).unwrap_err().to_string();
            assert!(e.contains(name) && e.contains(needle), "{name}: {e}");
            assert!(!e.contains('\n'), "{e}");
        }
        assert!(read_profile_csv(&dir.path().join("missing.csv")).is_err());
    }

    #[test]
    fn a_malformed_row_keeps_the_csv_readers_error_as_its_source() {
        use std::error::Error;
        let dir = tempfile::tempdir().unwrap();
        let p = write(dir.path(), "short.csv", "r_mm,displacement_mm\n0,1\n1\n");
        let e = read_profile_csv(&p).unwrap_err();
        assert!(matches!(e, IoError::Parse { .. }), "{e}");
        let source = e.source().expect("the CSV reader's error");
        assert!(source.downcast_ref::<csv::Error>().is_some(), "{source:?}");
        assert!(e.to_string().contains(&source.to_string()), "{e}");
    }
}
