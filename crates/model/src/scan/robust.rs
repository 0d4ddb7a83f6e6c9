//! Robust statistics for the measured displacements: medians, the outlier rules, and the
//! radial bins.

use super::error::DropReason;
use super::lsq::solve_spd;
use super::raw_profile::RawSample;

/// The median absolute deviation times this estimates a normal distribution's standard
/// deviation.
const MAD_TO_SIGMA: f64 = 1.4826;

/// The fewest measurements a radial bin needs before its own median and spread judge them.
const MIN_BIN_FOR_OUTLIERS: usize = 5;

/// In line mode a measurement is predicted from the others within this many steps of its r.
const LINE_WINDOW_STEPS: f64 = 2.0;

/// One measurement: where it was taken and how far the skin moved there.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Measured {
    /// Rest distance from the contact, mm.
    pub r_mm: f64,
    /// Displacement along the measuring direction, mm.
    pub d_mm: f64,
}

/// A measurement, or why there is none.
pub(crate) type Measurement = Result<Measured, DropReason>;

/// The median of the values (`None` when empty).
pub(crate) fn median(mut values: Vec<f64>) -> Option<f64> {
    if values.is_empty() {
        return None;
    }
    values.sort_by(f64::total_cmp);
    let n = values.len();
    Some(if n % 2 == 1 {
        values[n / 2]
    } else {
        0.5 * (values[n / 2 - 1] + values[n / 2])
    })
}

/// Median and robust standard deviation (1.4826 × median absolute deviation).
fn median_sigma(values: Vec<f64>) -> Option<(f64, f64)> {
    let m = median(values.clone())?;
    let mad = median(values.into_iter().map(|v| (v - m).abs()).collect())?;
    Some((m, MAD_TO_SIGMA * mad))
}

/// The rule that calls a measurement an outlier: farther from the median of its neighbours
/// than `k` robust standard deviations of them, and than `floor_mm`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct OutlierRule {
    /// Robust standard deviations allowed.
    pub k: f64,
    /// The smallest deviation ever called an outlier, mm.
    pub floor_mm: f64,
}

/// Line mode: each measurement against a quadratic in r fitted by least squares to the other
/// measurements within 2 steps of its r (both sides of the line pooled, so the cone point at
/// the contact is no kink), the residuals judged against `k` robust standard deviations of
/// all residuals (and the floor). The worst offender is dropped and the rest judged again,
/// until none is left, so one outlier does not unseat its neighbours. The measurement at the
/// smallest r (the contact, which nothing on its far side predicts) is not judged.
pub(crate) fn mark_line_outliers(
    measurements: &mut [Measurement],
    step_mm: f64,
    rule: OutlierRule,
) {
    loop {
        let mut valid: Vec<(usize, Measured)> = measurements
            .iter()
            .enumerate()
            .filter_map(|(i, m)| m.ok().map(|m| (i, m)))
            .collect();
        valid.sort_by(|a, b| a.1.r_mm.total_cmp(&b.1.r_mm));
        let reach = LINE_WINDOW_STEPS * step_mm * (1.0 + 1e-9);
        let mut residuals: Vec<(usize, f64)> = Vec::new();
        let mut lo = 0;
        for (pos, &(i, m)) in valid.iter().enumerate().skip(1) {
            while valid[lo].1.r_mm < m.r_mm - reach {
                lo += 1;
            }
            let neighbours = valid[lo..]
                .iter()
                .enumerate()
                .take_while(|(_, (_, n))| n.r_mm <= m.r_mm + reach)
                .filter(|&(k, _)| lo + k != pos)
                .map(|(_, &(_, n))| ((n.r_mm - m.r_mm) / step_mm, n.d_mm));
            if let Some(predicted) = predict_at_zero(neighbours) {
                residuals.push((i, m.d_mm - predicted));
            }
        }
        let Some(sigma) = median(residuals.iter().map(|(_, e)| e.abs()).collect()) else {
            return;
        };
        let limit = (rule.k * MAD_TO_SIGMA * sigma).max(rule.floor_mm);
        match residuals
            .iter()
            .max_by(|a, b| a.1.abs().total_cmp(&b.1.abs()))
        {
            Some(&(i, e)) if e.abs() > limit => measurements[i] = Err(DropReason::Outlier),
            _ => return,
        }
    }
}

/// The value at x = 0 of the least-squares quadratic through points `(x, y)` (x in steps), or
/// of the line when they do not determine a quadratic; `None` for fewer than 2 distinct x.
fn predict_at_zero(points: impl Iterator<Item = (f64, f64)>) -> Option<f64> {
    let mut a = [[0.0; 3]; 3];
    let mut b = [0.0; 3];
    for (x, y) in points {
        let phi = [1.0, x, x * x];
        for i in 0..3 {
            for j in 0..3 {
                a[i][j] += phi[i] * phi[j];
            }
            b[i] += phi[i] * y;
        }
    }
    if let Some(c) = solve_spd(&a, &b) {
        return Some(c[0]);
    }
    let line = [[a[0][0], a[0][1]], [a[1][0], a[1][1]]];
    solve_spd(&line, &[b[0], b[1]]).map(|c| c[0])
}

/// The bin of a rest distance: bins of width `step_mm` centred on multiples of it.
fn bin_of(r_mm: f64, step_mm: f64) -> usize {
    // Non-negative and bounded by the sampling radius, so the cast is exact.
    (r_mm / step_mm).round() as usize
}

/// Radial mode: each measurement against the median and spread of its radial bin (bins of
/// fewer than 5 measurements are not judged).
pub(crate) fn mark_bin_outliers(measurements: &mut [Measurement], step_mm: f64, rule: OutlierRule) {
    let bins = group_by_bin(measurements, step_mm);
    for members in bins {
        if members.len() < MIN_BIN_FOR_OUTLIERS {
            continue;
        }
        let values: Vec<f64> = members.iter().map(|&(_, m)| m.d_mm).collect();
        if let Some((m, sigma)) = median_sigma(values) {
            let limit = (rule.k * sigma).max(rule.floor_mm);
            for (i, v) in members {
                if (v.d_mm - m).abs() > limit {
                    measurements[i] = Err(DropReason::Outlier);
                }
            }
        }
    }
}

/// The valid measurements grouped by radial bin (index into `measurements`, value), bins in
/// increasing r, empty bins left out.
fn group_by_bin(measurements: &[Measurement], step_mm: f64) -> Vec<Vec<(usize, Measured)>> {
    let mut bins: Vec<Vec<(usize, Measured)>> = Vec::new();
    for (i, m) in measurements.iter().enumerate() {
        if let Ok(m) = m {
            let b = bin_of(m.r_mm, step_mm);
            if bins.len() <= b {
                bins.resize_with(b + 1, Vec::new);
            }
            bins[b].push((i, *m));
        }
    }
    bins.retain(|b| !b.is_empty());
    bins
}

/// Radial mode: the mean r and displacement of each bin, with its count and spread.
pub(crate) fn radial_bins(measurements: &[Measurement], step_mm: f64) -> Vec<RawSample> {
    group_by_bin(measurements, step_mm)
        .into_iter()
        .map(|members| {
            let n = members.len() as f64;
            let r_mm = members.iter().map(|(_, m)| m.r_mm).sum::<f64>() / n;
            let mean = members.iter().map(|(_, m)| m.d_mm).sum::<f64>() / n;
            let var = members
                .iter()
                .map(|(_, m)| (m.d_mm - mean).powi(2))
                .sum::<f64>()
                / n;
            RawSample {
                r_mm,
                displacement_mm: mean,
                count: members.len(),
                spread_mm: var.sqrt(),
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(r_mm: f64, d_mm: f64) -> Measurement {
        Ok(Measured { r_mm, d_mm })
    }

    #[test]
    fn median_and_spread() {
        assert_eq!(median(vec![]), None);
        assert_eq!(median(vec![3.0, 1.0, 2.0]), Some(2.0));
        assert_eq!(median(vec![4.0, 1.0, 2.0, 3.0]), Some(2.5));
        // 1, 2, 3, 4, 100: median 3, deviations 2, 1, 0, 1, 97 → MAD 1.
        let (m, s) = median_sigma(vec![1.0, 2.0, 3.0, 4.0, 100.0]).unwrap();
        assert_eq!(m, 3.0);
        assert!((s - MAD_TO_SIGMA).abs() < 1e-15);
    }

    #[test]
    fn a_spike_on_a_line_is_dropped_and_its_neighbours_kept() {
        let rule = OutlierRule {
            k: 6.0,
            floor_mm: 0.1,
        };
        // Both sides of a line through a smooth dent d = -5 exp(-r²/8) with a little jitter,
        // one spike, one missing sample.
        let dent = |r: f64| -5.0 * (-r * r / 8.0).exp();
        let mut m: Vec<Measurement> = (-20i32..=20)
            .map(|k| {
                let r = 0.5 * f64::from(k.abs());
                at(r, dent(r) + 0.002 * f64::from(k.rem_euclid(3)))
            })
            .collect();
        m[27] = at(3.5, dent(3.5) + 1.0);
        m[12] = Err(DropReason::NoHit);
        mark_line_outliers(&mut m, 0.5, rule);
        let dropped: Vec<usize> = (0..m.len()).filter(|&i| m[i].is_err()).collect();
        assert_eq!(dropped, vec![12, 27]);
        assert_eq!(m[27], Err(DropReason::Outlier));
        // At the end of the line it is predicted from one side.
        m[0] = at(10.0, -1.0);
        mark_line_outliers(&mut m, 0.5, rule);
        assert_eq!(m[0], Err(DropReason::Outlier));
        // The contact (smallest r) is not judged; nor is anything when the rule is off.
        m[20] = at(0.0, -9.0);
        mark_line_outliers(&mut m, 0.5, rule);
        assert!(m[20].is_ok());
        m[5] = at(7.5, 3.0);
        let off = OutlierRule {
            k: f64::INFINITY,
            floor_mm: 0.1,
        };
        mark_line_outliers(&mut m, 0.5, off);
        assert!(m[5].is_ok());
    }

    #[test]
    fn bins_average_and_judge_their_members() {
        let rule = OutlierRule {
            k: 6.0,
            floor_mm: 0.05,
        };
        let mut m = vec![at(0.0, -5.0)];
        for k in 0..8 {
            m.push(at(0.5 + 0.01 * k as f64, -4.0 + 0.01 * (k % 2) as f64));
        }
        m.push(at(0.52, -1.0));
        m.push(Err(DropReason::NoHit));
        m.push(at(1.49, -2.0));
        mark_bin_outliers(&mut m, 0.5, rule);
        assert_eq!(m[9], Err(DropReason::Outlier));
        let bins = radial_bins(&m, 0.5);
        assert_eq!(bins.len(), 3);
        assert_eq!((bins[0].count, bins[0].displacement_mm), (1, -5.0));
        assert_eq!(bins[1].count, 8);
        assert!((bins[1].displacement_mm + 3.995).abs() < 1e-12);
        assert!((bins[1].spread_mm - 0.005).abs() < 1e-12);
        assert!((bins[1].r_mm - 0.535).abs() < 1e-12);
        assert_eq!((bins[2].count, bins[2].r_mm), (1, 1.49));
    }
}
