//! Opening files for reading and replacing files atomically.

use crate::IoError;
use std::fs::{self, File, OpenOptions};
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// Opens `path` for reading and returns it with its size in bytes. Refuses folders and other
/// non-regular files (a FIFO or `/dev/zero` could otherwise be read forever).
pub(crate) fn open_regular(path: &Path) -> Result<(File, u64), IoError> {
    let file = File::open(path).map_err(|e| IoError::read(path, e))?;
    let meta = file.metadata().map_err(|e| IoError::read(path, e))?;
    if meta.is_dir() {
        return Err(IoError::read(
            path,
            io::Error::other("it is a folder, not a file"),
        ));
    }
    if !meta.is_file() {
        return Err(IoError::read(path, io::Error::other("not a regular file")));
    }
    Ok((file, meta.len()))
}

/// A TOML file's text: a regular file of at most `max_bytes`, UTF-8; `too_large(size)` is the
/// error for a bigger one.
pub(crate) fn read_toml_text(
    path: &Path,
    max_bytes: u64,
    too_large: impl FnOnce(u64) -> IoError,
) -> Result<String, IoError> {
    let (file, len) = open_regular(path)?;
    if len > max_bytes {
        return Err(too_large(len));
    }
    let mut bytes = Vec::new();
    io::Read::read_to_end(&mut io::Read::take(file, max_bytes + 1), &mut bytes)
        .map_err(|e| IoError::read(path, e))?;
    String::from_utf8(bytes).map_err(|e| {
        IoError::parse(
            path,
            "TOML",
            format!("not UTF-8 text (byte {})", e.utf8_error().valid_up_to()),
        )
    })
}

/// Calls `each(line_number, line)` for every line of a text file, numbered from 1. Bytes that
/// are not UTF-8 (names and comments may hold any) are replaced, so keywords and numbers,
/// which are ASCII, still parse.
pub(crate) fn for_each_line(
    path: &Path,
    mut each: impl FnMut(usize, &str) -> Result<(), IoError>,
) -> Result<(), IoError> {
    let (file, _) = open_regular(path)?;
    let mut reader = io::BufReader::new(file);
    let mut bytes = Vec::new();
    let mut line_no = 0usize;
    loop {
        bytes.clear();
        let n = io::BufRead::read_until(&mut reader, b'\n', &mut bytes)
            .map_err(|e| IoError::read(path, e))?;
        if n == 0 {
            return Ok(());
        }
        line_no += 1;
        each(line_no, &String::from_utf8_lossy(&bytes))?;
    }
}

/// Distinguishes temporary files of concurrent writes from one process.
static TEMP_COUNTER: AtomicU64 = AtomicU64::new(0);

/// Writes `path` through `fill`: the bytes go to a new temporary file in the same folder, which
/// is flushed, synced and renamed over `path` only when `fill` succeeded. On any failure the
/// temporary file is removed and `path` is left as it was.
pub(crate) fn write_atomically(
    path: &Path,
    fill: impl FnOnce(&mut BufWriter<File>) -> io::Result<()>,
) -> Result<(), IoError> {
    let Some(name) = path.file_name() else {
        return Err(IoError::write(
            path,
            io::Error::other("the path names no file"),
        ));
    };
    let folder = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let n = TEMP_COUNTER.fetch_add(1, Ordering::Relaxed);
    let mut temp_name = std::ffi::OsString::from(".");
    temp_name.push(name);
    temp_name.push(format!(".{}.{n}.tmp", std::process::id()));
    let temp = folder.join(temp_name);

    let file = OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(&temp)
        .map_err(|e| {
            if e.kind() == io::ErrorKind::NotFound && !folder.is_dir() {
                let missing = format!("the folder {} does not exist", folder.display());
                IoError::write(path, io::Error::other(missing))
            } else {
                IoError::write(path, e)
            }
        })?;
    let result = (|| {
        let mut out = BufWriter::new(file);
        fill(&mut out)?;
        out.flush()?;
        let file = out.into_inner().map_err(|e| e.into_error())?;
        file.sync_all()?;
        drop(file);
        fs::rename(&temp, path)
    })();
    if let Err(e) = result {
        // Best effort: the temporary file is ours and incomplete.
        let _ = fs::remove_file(&temp);
        return Err(IoError::write(path, e));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn failed_write_leaves_nothing_behind() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("out.txt");
        fs::write(&target, b"old").unwrap();
        let err = write_atomically(&target, |w| {
            w.write_all(b"partial")?;
            Err(io::Error::other("disk on fire"))
        })
        .unwrap_err();
        let msg = err.to_string();
        assert!(
            msg.contains("out.txt") && msg.contains("disk on fire"),
            "{msg}"
        );
        assert_eq!(fs::read(&target).unwrap(), b"old");
        let names: Vec<_> = fs::read_dir(dir.path()).unwrap().collect();
        assert_eq!(names.len(), 1, "temporary file left behind: {names:?}");
    }

    #[test]
    fn successful_write_replaces_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("out.txt");
        fs::write(&target, b"old").unwrap();
        write_atomically(&target, |w| w.write_all(b"new")).unwrap();
        assert_eq!(fs::read(&target).unwrap(), b"new");
        assert_eq!(fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    #[test]
    fn missing_folder_and_folders_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("no/such/folder/out.txt");
        let msg = write_atomically(&target, |w| w.write_all(b"x"))
            .unwrap_err()
            .to_string();
        assert!(
            msg.starts_with("cannot write ")
                && msg.contains("out.txt")
                && msg.contains("the folder")
                && msg.contains("does not exist"),
            "{msg}"
        );

        let msg = open_regular(dir.path()).unwrap_err().to_string();
        assert!(msg.contains("folder"), "{msg}");
    }
}
