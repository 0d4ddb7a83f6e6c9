//! XYZ point text: one `x y z` per line.

use super::parse_xyz;
use crate::IoError;
use crate::file::for_each_line;
use clem_geom::DVec3;
use std::path::Path;

const FORMAT: &str = "XYZ";

/// Reads one point per line from the first three numbers, separated by spaces, tabs or
/// commas; later columns, blank lines and `#` comment lines are ignored.
pub(super) fn read(path: &Path) -> Result<Vec<DVec3>, IoError> {
    let mut points = Vec::new();
    for_each_line(path, |line_no, line| {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            return Ok(());
        }
        let mut words = line
            .split(|c: char| c.is_ascii_whitespace() || c == ',')
            .filter(|w| !w.is_empty());
        points.push(parse_xyz(&mut words, path, FORMAT, line_no, "a point")?);
        Ok(())
    })?;
    Ok(points)
}

#[cfg(test)]
mod tests {
    use crate::mesh::read_points;
    use clem_geom::DVec3;
    use std::fs;

    #[test]
    fn reads_columns_with_any_separator() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("scan.XYZ");
        fs::write(
            &path,
            "# scan\n1 2 3\n\n4.5,-5,6e1, 0.1\r\n\t7\t8\t9 1 1 1\n",
        )
        .unwrap();
        assert_eq!(
            read_points(&path).unwrap(),
            vec![
                DVec3::new(1.0, 2.0, 3.0),
                DVec3::new(4.5, -5.0, 60.0),
                DVec3::new(7.0, 8.0, 9.0)
            ]
        );
    }

    #[test]
    fn bad_lines_are_refused_with_line_numbers() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("bad.xyz");
        for (text, expected) in [
            ("1 2 3\n1 2\n", "line 2: a point needs x, y and z"),
            ("X Y Z\n1 2 3\n", "line 1: 'X' is not a number"),
        ] {
            fs::write(&path, text).unwrap();
            let msg = read_points(&path).unwrap_err().to_string();
            assert!(
                msg.contains("bad.xyz is not a valid XYZ file") && msg.contains(expected),
                "{msg}"
            );
        }
    }
}
