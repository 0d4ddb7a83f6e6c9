//! Finding the DICOM series in a folder: which files are DICOM, their headers, grouped by
//! SeriesInstanceUID, and the one series asked for.

use super::check::check_structure;
use super::header::{SliceHeader, read_header};
use crate::IoError;
use rayon::prelude::*;
use std::collections::BTreeMap;
use std::io::Read;
use std::path::Path;

/// One DICOM series found in a folder.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SeriesInfo {
    /// SeriesInstanceUID (empty when the files carry none).
    pub uid: String,
    /// SeriesDescription (empty when absent).
    pub description: String,
    /// Modality, e.g. `"CT"` (empty when absent).
    pub modality: String,
    /// Number of files (slices) in the series.
    pub slices: usize,
}

impl SeriesInfo {
    /// The series of these slices (at least one, all of one series).
    pub(super) fn of(slices: &[SliceHeader]) -> Self {
        let first = &slices[0];
        Self {
            uid: first.series_uid.clone(),
            description: first.description.clone(),
            modality: first.modality.clone(),
            slices: slices.len(),
        }
    }

    /// One line for messages: `UID ("description", CT, 141 slices)`.
    fn line(&self) -> String {
        // Escaped: the strings come from the files and may hold line breaks.
        format!(
            "{} (\"{}\", {}, {} slices)",
            self.uid.escape_debug(),
            self.description.escape_debug(),
            if self.modality.is_empty() {
                "?".to_string()
            } else {
                self.modality.escape_debug().to_string()
            },
            self.slices
        )
    }
}

/// Whether a file starts like a DICOM file (with or without the 128-byte preamble).
fn looks_like_dicom(path: &Path) -> Result<bool, IoError> {
    let mut f = std::fs::File::open(path).map_err(|e| IoError::read(path, e))?;
    let mut head = [0u8; 132];
    let mut n = 0;
    while n < head.len() {
        let got = f.read(&mut head[n..]).map_err(|e| IoError::read(path, e))?;
        if got == 0 {
            break;
        }
        n += got;
    }
    Ok((n >= 132 && &head[128..132] == b"DICM") || (n >= 4 && &head[0..4] == b"DICM"))
}

/// Reads the headers of every DICOM file in `folder` (in file-name order) and counts the
/// files that are not DICOM.
pub(super) fn scan(folder: &Path) -> Result<(Vec<SliceHeader>, usize), IoError> {
    let entries = std::fs::read_dir(folder).map_err(|e| IoError::read(folder, e))?;
    let mut files = Vec::new();
    for entry in entries {
        let entry = entry.map_err(|e| IoError::read(folder, e))?;
        let path = entry.path();
        if path.is_file() {
            files.push(path);
        }
    }
    files.sort();
    let parsed: Vec<Option<SliceHeader>> = files
        .par_iter()
        .map(|path| {
            if !looks_like_dicom(path)? {
                return Ok(None);
            }
            check_structure(path, true)?;
            read_header(path).map(Some)
        })
        .collect::<Result<_, IoError>>()?;
    let skipped = parsed.iter().filter(|h| h.is_none()).count();
    let headers: Vec<SliceHeader> = parsed.into_iter().flatten().collect();
    if headers.is_empty() {
        return Err(IoError::NoDicom {
            path: folder.to_path_buf(),
            skipped,
        });
    }
    Ok((headers, skipped))
}

/// Groups headers by SeriesInstanceUID, sorted by UID.
pub(super) fn group(headers: &[SliceHeader]) -> Vec<(String, Vec<SliceHeader>)> {
    let mut map: BTreeMap<String, Vec<SliceHeader>> = BTreeMap::new();
    for h in headers {
        map.entry(h.series_uid.clone()).or_default().push(h.clone());
    }
    map.into_iter().collect()
}

/// The series `series_uid` of `groups`, or the only one when `None`; otherwise
/// [`IoError::NoSuchSeries`] listing those there are.
pub(super) fn pick(
    folder: &Path,
    mut groups: Vec<(String, Vec<SliceHeader>)>,
    series_uid: Option<&str>,
) -> Result<(String, Vec<SliceHeader>), IoError> {
    let index = match series_uid {
        Some(uid) => groups.iter().position(|(u, _)| u == uid),
        None if groups.len() == 1 => Some(0),
        None => None,
    };
    match index {
        Some(i) => Ok(groups.swap_remove(i)),
        None => Err(IoError::NoSuchSeries {
            path: folder.to_path_buf(),
            requested: series_uid.map(str::to_string),
            available: groups
                .iter()
                .map(|(_, s)| SeriesInfo::of(s).line())
                .collect(),
        }),
    }
}
