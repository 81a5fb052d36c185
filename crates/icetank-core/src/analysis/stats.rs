//! Load statistics over a steady window (SPEC §2.10).

use crate::math::Real;
use serde::{Deserialize, Serialize};

/// How peaks of a loading cycle are told apart (choice, documented in docs/analysis.md).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct PeakRule {
    /// Smallest time between two counted peaks, s.
    pub min_separation: Real,
    /// Smallest prominence, as a fraction of the window's standard deviation.
    pub min_prominence_std: Real,
}

impl Default for PeakRule {
    fn default() -> Self {
        PeakRule { min_separation: 0.1, min_prominence_std: 0.5 }
    }
}

/// Statistics of one signal over a window.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Statistics {
    pub mean: Real,
    pub std: Real,
    pub max: Real,
    pub min: Real,
    /// Mean of the per-cycle maxima (NaN-free: equals `max` when no peak is found).
    pub mean_peak: Real,
    pub n_peaks: usize,
    /// Frequency of the largest spectral line of the demeaned signal, Hz (0 when flat).
    pub dominant_frequency: Real,
    pub samples: usize,
}

/// Indices of samples with `t0 <= t <= t1`.
pub fn window(times: &[Real], t0: Real, t1: Real) -> std::ops::Range<usize> {
    let start = times.partition_point(|&t| t < t0);
    let end = times.partition_point(|&t| t <= t1);
    start..end.max(start)
}

/// Mean, std (population), extremes, mean peak and dominant frequency of `values` sampled at
/// `times` (uniformly spaced).
pub fn statistics(times: &[Real], values: &[Real], rule: &PeakRule) -> Statistics {
    let n = values.len();
    if n == 0 {
        return Statistics::default();
    }
    let mean = values.iter().sum::<Real>() / n as Real;
    let var = values.iter().map(|v| (v - mean) * (v - mean)).sum::<Real>() / n as Real;
    let std = var.sqrt();
    let max = values.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    let min = values.iter().cloned().fold(f64::INFINITY, f64::min);
    let peaks = find_peaks(times, values, rule.min_separation, rule.min_prominence_std * std);
    let mean_peak =
        if peaks.is_empty() { max } else { peaks.iter().map(|&i| values[i]).sum::<Real>() / peaks.len() as Real };
    Statistics {
        mean,
        std,
        max,
        min,
        mean_peak,
        n_peaks: peaks.len(),
        dominant_frequency: dominant_frequency(times, values),
        samples: n,
    }
}

/// Peaks: local maxima whose prominence (height above the higher of the two lowest points
/// between the peak and the nearest higher sample on either side) is at least
/// `min_prominence`, then thinned so no two are closer than `min_separation`, keeping the
/// higher one.
pub fn find_peaks(times: &[Real], values: &[Real], min_separation: Real, min_prominence: Real) -> Vec<usize> {
    let n = values.len();
    if n < 3 {
        return Vec::new();
    }
    let mut candidates = Vec::new();
    let mut i = 1;
    while i < n - 1 {
        if values[i] > values[i - 1] {
            // Plateaus: take the first sample of a flat top.
            let mut j = i;
            while j + 1 < n && values[j + 1] == values[i] {
                j += 1;
            }
            if j + 1 < n && values[j + 1] < values[i] {
                candidates.push(i);
            }
            i = j + 1;
        } else {
            i += 1;
        }
    }
    let prominence = |p: usize| -> Real {
        let h = values[p];
        let mut left_min = h;
        let mut k = p;
        while k > 0 {
            k -= 1;
            if values[k] > h {
                break;
            }
            left_min = left_min.min(values[k]);
        }
        let mut right_min = h;
        let mut k = p;
        while k + 1 < n {
            k += 1;
            if values[k] > h {
                break;
            }
            right_min = right_min.min(values[k]);
        }
        h - left_min.max(right_min)
    };
    let mut prominent: Vec<usize> = candidates.into_iter().filter(|&p| prominence(p) >= min_prominence).collect();
    // Highest first; drop any within the separation of a kept one.
    let mut order = prominent.clone();
    order.sort_by(|&a, &b| values[b].total_cmp(&values[a]).then(a.cmp(&b)));
    let mut kept: Vec<usize> = Vec::new();
    for p in order {
        if kept.iter().all(|&q| (times[p] - times[q]).abs() >= min_separation) {
            kept.push(p);
        }
    }
    kept.sort_unstable();
    prominent.retain(|p| kept.contains(p));
    prominent
}

/// Frequency of the largest line of the amplitude spectrum of the demeaned signal, Hz.
pub fn dominant_frequency(times: &[Real], values: &[Real]) -> Real {
    let n = values.len();
    if n < 4 {
        return 0.0;
    }
    let dt = (times[n - 1] - times[0]) / (n - 1) as Real;
    if dt <= 0.0 {
        return 0.0;
    }
    let mean = values.iter().sum::<Real>() / n as Real;
    let mut buf: Vec<rustfft::num_complex::Complex<Real>> =
        values.iter().map(|v| rustfft::num_complex::Complex::new(v - mean, 0.0)).collect();
    let mut planner = rustfft::FftPlanner::new();
    planner.plan_fft_forward(n).process(&mut buf);
    let (best, power) =
        (1..n / 2 + 1).map(|k| (k, buf[k].norm_sqr())).fold((0, 0.0), |a, b| if b.1 > a.1 { b } else { a });
    if power <= 1e-24 * n as Real { 0.0 } else { best as Real / (n as Real * dt) }
}

/// Student t quantile t_{0.975, ν} (two-sided 95%) for ν degrees of freedom.
pub fn student_t_975(dof: usize) -> Real {
    const TABLE: [Real; 30] = [
        12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160, 2.145, 2.131,
        2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056, 2.052, 2.048, 2.045, 2.042,
    ];
    match dof {
        0 => f64::INFINITY,
        d if d <= 30 => TABLE[d - 1],
        d => 1.960 + 2.4 / d as Real,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    fn uniform(n: usize, rate: Real) -> Vec<Real> {
        (0..n).map(|i| i as Real / rate).collect()
    }

    #[test]
    fn constant_signal() {
        let t = uniform(1000, 1000.0);
        let v = vec![3.5; 1000];
        let s = statistics(&t, &v, &PeakRule::default());
        assert_eq!(s.mean, 3.5);
        assert_eq!(s.std, 0.0);
        assert_eq!((s.max, s.min, s.mean_peak, s.n_peaks), (3.5, 3.5, 3.5, 0));
        assert_eq!(s.dominant_frequency, 0.0);
    }

    #[test]
    fn sine_mean_std_and_frequency() {
        let t = uniform(10_000, 1000.0);
        let v: Vec<Real> = t.iter().map(|t| 2.0 + 3.0 * (2.0 * std::f64::consts::PI * 2.5 * t).sin()).collect();
        let s = statistics(&t, &v, &PeakRule::default());
        assert!((s.mean - 2.0).abs() < 1e-6);
        assert!((s.std - 3.0 / 2f64.sqrt()).abs() < 1e-3);
        assert!((s.dominant_frequency - 2.5).abs() < 0.01);
        assert_eq!(s.n_peaks, 25);
        assert!((s.mean_peak - 5.0).abs() < 1e-3);
    }

    #[test]
    fn sawtooth_peaks_with_noise() {
        // Ramps from 0 to a known peak over 0.5 s, then drops: 20 cycles of peaks 8..12 N.
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let rate = 1000.0;
        let mut t = Vec::new();
        let mut v = Vec::new();
        let mut peaks = Vec::new();
        for c in 0..20 {
            let p = 8.0 + 4.0 * ((c * 7) % 5) as Real / 4.0;
            peaks.push(p);
            for k in 0..500 {
                t.push((c * 500 + k) as Real / rate);
                v.push(p * k as Real / 499.0 + rng.gen_range(-0.2..0.2));
            }
        }
        // The last ramp ends in a drop too.
        t.push(10.0);
        v.push(0.0);
        let s = statistics(&t, &v, &PeakRule::default());
        assert_eq!(s.n_peaks, 20, "one peak per cycle");
        let expect = peaks.iter().sum::<Real>() / 20.0;
        assert!((s.mean_peak - expect).abs() < 0.25, "mean peak {} vs {}", s.mean_peak, expect);
        assert!((s.dominant_frequency - 2.0).abs() < 0.05);
        assert!((s.mean - expect / 2.0).abs() < 0.1);
    }

    #[test]
    fn window_selects_inclusive_range() {
        let t = uniform(11, 10.0);
        assert_eq!(window(&t, 0.2, 0.5), 2..6);
        assert_eq!(window(&t, 2.0, 3.0), 11..11);
    }
}
