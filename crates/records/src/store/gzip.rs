//! The session logs' compression: gzip (flate2's default level) into the row, and back out.

use std::io::{Read, Write};

/// `bytes` gzipped.
pub(super) fn gzip(bytes: &[u8]) -> std::io::Result<Vec<u8>> {
    let mut enc = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::default());
    enc.write_all(bytes)?;
    enc.finish()
}

/// The bytes a gzip stream holds.
pub(super) fn gunzip(bytes: &[u8]) -> std::io::Result<Vec<u8>> {
    let mut out = Vec::new();
    flate2::read::GzDecoder::new(bytes).read_to_end(&mut out)?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_log_round_trips_and_garbage_is_an_error() {
        let text = b"{\"kind\":\"tick\",\"n\":1}\n".repeat(100);
        let packed = gzip(&text).unwrap_or_default();
        assert!(
            !packed.is_empty() && packed.len() * 5 < text.len(),
            "{}",
            packed.len()
        );
        assert_eq!(gunzip(&packed).ok(), Some(text));
        assert!(gunzip(b"not gzip").is_err());
    }
}
