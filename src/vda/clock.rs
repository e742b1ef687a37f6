//! The header's timestamps: ISO 8601 in UTC, to the millisecond
//! (`2017-04-15T11:40:03.120Z`), from and to seconds since the Unix epoch.

/// The timestamp of `unix_s` seconds since 1970-01-01T00:00:00Z.
pub fn iso8601(unix_s: f64) -> String {
    let ms_total = (unix_s.max(0.0) * 1000.0).round() as i64;
    let (days, ms_of_day) = (ms_total.div_euclid(86_400_000), ms_total.rem_euclid(86_400_000));
    let (y, m, d) = civil_from_days(days);
    let (h, min, s, ms) =
        (ms_of_day / 3_600_000, ms_of_day / 60_000 % 60, ms_of_day / 1000 % 60, ms_of_day % 1000);
    format!("{y:04}-{m:02}-{d:02}T{h:02}:{min:02}:{s:02}.{ms:03}Z")
}

/// Seconds since the Unix epoch of an ISO 8601 UTC timestamp as the
/// standard writes them (`2017-04-15T11:40:03.12Z`); `None` for any other form.
pub fn parse_iso8601(ts: &str) -> Option<f64> {
    let ts = ts.strip_suffix('Z')?;
    let (date, time) = ts.split_once('T')?;
    let mut d = date.splitn(3, '-').map(|p| p.parse::<i64>().ok());
    let (y, m, day) = (d.next()??, d.next()??, d.next()??);
    let mut t = time.splitn(3, ':');
    let (h, min) = (t.next()?.parse::<i64>().ok()?, t.next()?.parse::<i64>().ok()?);
    let sec = t.next()?.parse::<f64>().ok()?;
    if !(1..=12).contains(&m) || !(1..=31).contains(&day) || !(0..24).contains(&h) || !(0..60).contains(&min)
    {
        return None;
    }
    Some((days_from_civil(y, m as u32, day as u32) * 86_400 + h * 3600 + min * 60) as f64 + sec)
}

/// Days since 1970-01-01 of a proleptic Gregorian date (the inverse of [`civil_from_days`]).
fn days_from_civil(y: i64, m: u32, d: u32) -> i64 {
    let y = if m <= 2 { y - 1 } else { y };
    let era = y.div_euclid(400);
    let yoe = y.rem_euclid(400);
    let mp = i64::from((m + 9) % 12);
    let doy = (153 * mp + 2) / 5 + i64::from(d) - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    era * 146_097 + doe - 719_468
}

/// Seconds since the Unix epoch, now.
pub fn unix_now_s() -> f64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0.0, |d| d.as_secs_f64())
}

/// The proleptic Gregorian date of a day count since 1970-01-01 (the
/// algorithm of H. Hinnant's `civil_from_days`: eras of 400 years).
fn civil_from_days(z: i64) -> (i64, u32, u32) {
    let z = z + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let m = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    (yoe + era * 400 + i64::from(m <= 2), m, d)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn known_instants_print_as_the_standard_writes_them() {
        assert_eq!(iso8601(0.0), "1970-01-01T00:00:00.000Z");
        // `date -u -d @1492256403.12`: the standard's own example instant.
        assert_eq!(iso8601(1_492_256_403.12), "2017-04-15T11:40:03.120Z");
        // A leap day, and the last millisecond of a century year.
        assert_eq!(iso8601(951_782_400.0), "2000-02-29T00:00:00.000Z");
        assert_eq!(iso8601(4_102_444_799.999), "2099-12-31T23:59:59.999Z");
    }

    #[test]
    fn a_timestamp_reads_back_as_the_instant_it_was_made_from() {
        for t in [0.0, 951_782_400.0, 1_492_256_403.12, 1_798_000_000.5, 4_102_444_799.999] {
            let back = parse_iso8601(&iso8601(t)).unwrap();
            assert!((back - t).abs() < 1e-6, "{t} → {} → {back}", iso8601(t));
        }
        assert_eq!(parse_iso8601("2017-04-15T11:40:03.12Z"), Some(1_492_256_403.12));
        assert_eq!(parse_iso8601("2017-04-15 11:40:03Z"), None);
        assert_eq!(parse_iso8601("2017-13-15T11:40:03Z"), None);
    }
}
