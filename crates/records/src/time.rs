use crate::RecordsError;
use std::time::{SystemTime, UNIX_EPOCH};

/// Now, as a record's timestamp.
///
/// Timestamps as the records store them: RFC 3339 in UTC with milliseconds
/// (`2026-12-20T11:15:01.250Z`), which sort as text in time order on both backends.
pub fn now_utc() -> String {
    let ms = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_millis() as i64)
        .unwrap_or(0);
    from_unix_ms(ms)
}

/// `ms` milliseconds after 1970-01-01T00:00:00Z as a record's timestamp.
pub fn from_unix_ms(ms: i64) -> String {
    let days = ms.div_euclid(86_400_000);
    let in_day = ms.rem_euclid(86_400_000);
    let (y, m, d) = civil_from_days(days);
    let (h, min, s, milli) = (
        in_day / 3_600_000,
        in_day / 60_000 % 60,
        in_day / 1000 % 60,
        in_day % 1000,
    );
    format!("{y:04}-{m:02}-{d:02}T{h:02}:{min:02}:{s:02}.{milli:03}Z")
}

/// The civil date of a day count from 1970-01-01 (H. Hinnant's `civil_from_days`, proleptic
/// Gregorian).
fn civil_from_days(z: i64) -> (i64, i64, i64) {
    let z = z + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    (y, m, d)
}

/// A `--since` bound: `YYYY-MM-DD`, optionally with `THH:MM` or `THH:MM:SS` (UTC), returned in
/// the stored form's prefix so that `started_at >= bound` selects from that instant on.
pub fn parse_since(text: &str) -> Result<String, RecordsError> {
    let bad = || {
        RecordsError::Invalid(format!(
            "--since '{text}': expected a UTC date YYYY-MM-DD, optionally with THH:MM[:SS]"
        ))
    };
    let t = text.trim().trim_end_matches('Z');
    let (date, clock) = match t.split_once(['T', ' ']) {
        Some((d, c)) => (d, Some(c)),
        None => (t, None),
    };
    let parts: Vec<&str> = date.split('-').collect();
    let [y, m, d] = parts.as_slice() else {
        return Err(bad());
    };
    let num = |s: &str, len: usize, lo: u32, hi: u32| -> Result<u32, RecordsError> {
        if s.len() != len || !s.bytes().all(|b| b.is_ascii_digit()) {
            return Err(bad());
        }
        let v: u32 = s.parse().map_err(|_| bad())?;
        if (lo..=hi).contains(&v) {
            Ok(v)
        } else {
            Err(bad())
        }
    };
    let (y, m, d) = (num(y, 4, 0, 9999)?, num(m, 2, 1, 12)?, num(d, 2, 1, 31)?);
    let mut out = format!("{y:04}-{m:02}-{d:02}");
    if let Some(clock) = clock {
        let parts: Vec<&str> = clock.split(':').collect();
        let (h, min, s) = match parts.as_slice() {
            [h, min] => (num(h, 2, 0, 23)?, num(min, 2, 0, 59)?, 0),
            [h, min, s] => (num(h, 2, 0, 23)?, num(min, 2, 0, 59)?, num(s, 2, 0, 60)?),
            _ => return Err(bad()),
        };
        out.push_str(&format!("T{h:02}:{min:02}:{s:02}"));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn known_instants() {
        assert_eq!(from_unix_ms(0), "1970-01-01T00:00:00.000Z");
        // 2000-03-01 (after a century leap day): 11 017 days.
        assert_eq!(
            from_unix_ms(11_017 * 86_400_000),
            "2000-03-01T00:00:00.000Z"
        );
        // 2026-12-20T11:15:01.250Z.
        assert_eq!(from_unix_ms(1_797_765_301_250), "2026-12-20T11:15:01.250Z");
    }

    #[test]
    fn since_bounds() {
        assert_eq!(
            parse_since("2026-12-20").ok().as_deref(),
            Some("2026-12-20")
        );
        assert_eq!(
            parse_since("2026-12-20T09:05").ok().as_deref(),
            Some("2026-12-20T09:05:00")
        );
        assert!(parse_since("2026-13-01").is_err());
        assert!(parse_since("yesterday").is_err());
        assert!("2026-12-20T00:00:00.000Z" >= "2026-12-20");
    }
}
