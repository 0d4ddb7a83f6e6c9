//! Label tables: the names of a label map's values, as ITK-SNAP label description files and
//! 3D Slicer colour tables.
//!
//! - ITK-SNAP (its "Label Description File", written by Segmentation → Export Label
//!   Descriptions): `#` comments, then one line per label
//!   `IDX R G B A VIS MSH "NAME"` (colour 0–255, opacity 0–1, visibility and mesh flags 0/1).
//! - 3D Slicer colour table (`.ctbl` / `.txt`): `#` comments, then `IDX NAME R G B A`
//!   (colour and opacity 0–255), the name without spaces.
//!
//! [`read_label_table`] reads either (told apart per line by the quoted name);
//! [`write_itksnap_labels`] writes the ITK-SNAP form. [`label_table_beside`] is where a label
//! map's table lies: `NAME.txt` beside `NAME.nii` / `NAME.nii.gz`.

use crate::IoError;
use crate::file::{for_each_line, write_atomically};
use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};

/// One label: its value, name and colour (sRGB 0–255).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LabelEntry {
    /// The label value in the map.
    pub value: i64,
    /// Its name.
    pub name: String,
    /// Its colour, sRGB 0–255.
    pub rgb: [u8; 3],
}

/// Where the label table of the label map `map` lies: `NAME.txt` beside `NAME.nii(.gz)`.
pub fn label_table_beside(map: &Path) -> PathBuf {
    let name = map
        .file_name()
        .map_or_else(String::new, |n| n.to_string_lossy().into_owned());
    let stem = name.trim_end_matches(".gz").trim_end_matches(".nii");
    map.with_file_name(format!("{stem}.txt"))
}

/// Reads an ITK-SNAP label description file or a 3D Slicer colour table: value → name.
///
/// # Errors
/// [`IoError::Read`] when the file cannot be read; [`IoError::Parse`] naming the line when a
/// line is neither form or a value is listed twice.
pub fn read_label_table(path: &Path) -> Result<BTreeMap<i64, String>, IoError> {
    let mut names = BTreeMap::new();
    let bad = |line: usize, reason: String| IoError::Parse {
        path: path.to_path_buf(),
        format: "label table",
        reason: format!("line {line}: {reason}"),
        source: None,
    };
    for_each_line(path, |n, line| {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            return Ok(());
        }
        let (value, name) = if let Some(open) = line.find('"') {
            // ITK-SNAP: IDX R G B A VIS MSH "NAME".
            let close = line[open + 1..]
                .find('"')
                .ok_or_else(|| bad(n, "the label's name has no closing quote".to_owned()))?;
            let fields: Vec<&str> = line[..open].split_whitespace().collect();
            if fields.len() != 7 {
                return Err(bad(
                    n,
                    format!(
                        "expected IDX R G B A VIS MSH \"NAME\", got {} numbers",
                        fields.len()
                    ),
                ));
            }
            (fields[0], line[open + 1..open + 1 + close].to_owned())
        } else {
            // 3D Slicer: IDX NAME R G B A.
            let fields: Vec<&str> = line.split_whitespace().collect();
            if fields.len() != 6 {
                return Err(bad(
                    n,
                    format!("expected IDX NAME R G B A, got {} fields", fields.len()),
                ));
            }
            (fields[0], fields[1].to_owned())
        };
        let value: i64 = value
            .parse()
            .map_err(|_| bad(n, format!("'{value}' is not an integer label value")))?;
        if names.insert(value, name).is_some() {
            return Err(bad(n, format!("label {value} is listed twice")));
        }
        Ok(())
    })?;
    Ok(names)
}

/// Writes an ITK-SNAP label description file (read by ITK-SNAP and by
/// [`read_label_table`]); label 0 is written hidden and transparent, the others opaque and
/// visible. Written atomically.
///
/// # Errors
/// [`IoError::Write`] when the file cannot be written.
pub fn write_itksnap_labels(path: &Path, labels: &[LabelEntry]) -> Result<(), IoError> {
    write_atomically(path, |w| {
        writeln!(w, "################################################")?;
        writeln!(w, "# ITK-SnAP Label Description File")?;
        writeln!(w, "# File format: ")?;
        writeln!(w, "# IDX   -R-  -G-  -B-  -A--  VIS MSH  LABEL")?;
        writeln!(w, "# Fields: ")?;
        writeln!(w, "#    IDX:   Zero-based index ")?;
        writeln!(w, "#    -R-:   Red color component (0..255)")?;
        writeln!(w, "#    -G-:   Green color component (0..255)")?;
        writeln!(w, "#    -B-:   Blue color component (0..255)")?;
        writeln!(w, "#    -A-:   Label transparency (0.00 .. 1.00)")?;
        writeln!(w, "#    VIS:   Label visibility (0 or 1)")?;
        writeln!(w, "#    IDX:   Label mesh visibility (0 or 1)")?;
        writeln!(w, "#  LABEL:   Label description ")?;
        writeln!(w, "################################################")?;
        for l in labels {
            let shown = u8::from(l.value != 0);
            let [r, g, b] = l.rgb;
            writeln!(
                w,
                "{:>5} {r:>5} {g:>4} {b:>4} {:>8} {shown:>2} {shown:>2}    \"{}\"",
                l.value,
                if shown == 1 { "1" } else { "0" },
                l.name.replace('"', "'")
            )?;
        }
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn itksnap_round_trip_slicer_tables_and_bad_lines() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("labels.txt");
        let entries = vec![
            LabelEntry {
                value: 0,
                name: "air".to_owned(),
                rgb: [0, 0, 0],
            },
            LabelEntry {
                value: 6,
                name: "subclavian vein".to_owned(),
                rgb: [38, 77, 217],
            },
        ];
        write_itksnap_labels(&path, &entries).unwrap();
        let names = read_label_table(&path).unwrap();
        assert_eq!(names.len(), 2);
        assert_eq!(names[&6], "subclavian vein");
        assert_eq!(names[&0], "air");
        let slicer = dir.path().join("colours.ctbl");
        std::fs::write(
            &slicer,
            "# Color table\n0 Background 0 0 0 0\n7 subclavian_artery 230 25 25 255\n",
        )
        .unwrap();
        assert_eq!(read_label_table(&slicer).unwrap()[&7], "subclavian_artery");
        for (text, needle) in [
            ("1 a 2 3\n", "line 1"),
            ("1 2 3 4 1 1 1 \"open\n", "closing quote"),
            ("x 1 2 3 1 1 1 \"a\"\n", "not an integer"),
            ("1 a 1 1 1 1\n1 b 1 1 1 1\n", "twice"),
        ] {
            std::fs::write(&slicer, text).unwrap();
            let e = read_label_table(&slicer).unwrap_err().to_string();
            assert!(
                e.contains(needle) && e.contains("colours.ctbl") && !e.contains('\n'),
                "{e}"
            );
        }
        assert_eq!(
            label_table_beside(Path::new("/d/labels.nii.gz")),
            PathBuf::from("/d/labels.txt")
        );
    }
}
