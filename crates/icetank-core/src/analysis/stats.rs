//! Load statistics over a steady window (SPEC §2.10).

use crate::math::Real;
use serde::{Deserialize, Serialize};

/// How the peaks of the loading cycles are found (choice, documented in docs/analysis.md).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "rule", rename_all = "snake_case")]
pub enum PeakRule {
    /// A failure event: the largest load of a loading phase that ends in a drop of at least
    /// `fraction` of that load within `within` seconds; only peaks above the window's mean
    /// count (a drop from a load below the mean is not a failure of the ice sheet).
    Drop {
        /// Fraction of the peak the load must lose (0.5: to half the peak).
        fraction: Real,
        /// Time within which it must lose it, s.
        within: Real,
    },
    /// Local maxima of prominence ≥ `min_prominence_std` standard deviations, thinned to one
    /// per `min_separation` seconds (the rule before failure events).
    Prominence {
        /// Smallest time between two counted peaks, s.
        min_separation: Real,
        /// Smallest prominence, as a fraction of the window's standard deviation.
        min_prominence_std: Real,
    },
}

impl Default for PeakRule {
    fn default() -> Self {
        PeakRule::Drop { fraction: 0.5, within: 0.1 }
    }
}

impl PeakRule {
    /// The prominence rule with its former defaults.
    pub fn prominence() -> Self {
        PeakRule::Prominence { min_separation: 0.1, min_prominence_std: 0.5 }
    }

    /// `drop` or `prominence`.
    pub fn name(&self) -> &'static str {
        match self {
            PeakRule::Drop { .. } => "drop",
            PeakRule::Prominence { .. } => "prominence",
        }
    }

    /// The rule named `drop` or `prominence`, with its defaults.
    pub fn by_name(name: &str) -> Option<Self> {
        match name {
            "drop" => Some(PeakRule::default()),
            "prominence" => Some(PeakRule::prominence()),
            _ => None,
        }
    }
}

/// Statistics of one signal over a window.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Statistics {
    pub mean: Real,
    /// 95 % interval of the mean ([`mean_ci95`]); None for fewer than 16 samples.
    pub mean_ci95: Option<[Real; 2]>,
    pub std: Real,
    pub max: Real,
    pub min: Real,
    /// Mean of the peaks the rule finds (one per failure event); None when it finds none, as
    /// in a signal that never fails (or one of the wrong sign: F_x of a towed structure is
    /// negative, its ice load is −F_x).
    pub mean_peak: Option<Real>,
    pub n_peaks: usize,
    /// 95 % interval of the mean peak across events (Student t); None below two peaks.
    pub mean_peak_ci95: Option<[Real; 2]>,
    /// Mean time between successive peaks, s; None below two peaks.
    pub mean_failure_period: Option<Real>,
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
    let peaks = peaks(times, values, rule);
    let heights: Vec<Real> = peaks.iter().map(|&i| values[i]).collect();
    let mean_peak = (!peaks.is_empty()).then(|| heights.iter().sum::<Real>() / peaks.len() as Real);
    let (mean_peak_ci95, mean_failure_period) = if let Some(mean_peak) = mean_peak
        && peaks.len() >= 2
    {
        let k = peaks.len() as Real;
        let var = heights.iter().map(|h| (h - mean_peak) * (h - mean_peak)).sum::<Real>() / (k - 1.0);
        let half = student_t_975(peaks.len() - 1) * (var / k).sqrt();
        let span = times[peaks[peaks.len() - 1]] - times[peaks[0]];
        (Some([mean_peak - half, mean_peak + half]), Some(span / (k - 1.0)))
    } else {
        (None, None)
    };
    Statistics {
        mean,
        mean_ci95: mean_ci95(values),
        std,
        max,
        min,
        mean_peak,
        n_peaks: peaks.len(),
        mean_peak_ci95,
        mean_failure_period,
        dominant_frequency: dominant_frequency(times, values),
        samples: n,
    }
}

/// Indices of the peaks of `values` under `rule` (the mean and standard deviation are those
/// of `values`).
pub fn peaks(times: &[Real], values: &[Real], rule: &PeakRule) -> Vec<usize> {
    let n = values.len().max(1) as Real;
    let mean = values.iter().sum::<Real>() / n;
    match *rule {
        PeakRule::Drop { fraction, within } => failure_peaks(times, values, fraction, within, mean),
        PeakRule::Prominence { min_separation, min_prominence_std } => {
            let std = (values.iter().map(|v| (v - mean) * (v - mean)).sum::<Real>() / n).sqrt();
            find_peaks(times, values, min_separation, min_prominence_std * std)
        }
    }
}

/// Failure events: a peak is the largest load of the last `within` seconds of a loading phase
/// at the moment the load has fallen to (1 − `fraction`) of it, provided the phase built it
/// up by that fraction too (from the lowest load since the previous event): a second dip on
/// the flank of one drop is not a new event. The phase then ends, and the next begins at that
/// sample. Peaks not above `floor` are not events. A sliding maximum over the trailing
/// `within` seconds keeps it linear in the samples and independent of the rate.
pub fn failure_peaks(times: &[Real], values: &[Real], fraction: Real, within: Real, floor: Real) -> Vec<usize> {
    let mut events = Vec::new();
    // The phase's samples in the trailing window with decreasing values, each with the lowest
    // load of the phase before it.
    let mut window: std::collections::VecDeque<(usize, Real)> = std::collections::VecDeque::new();
    let mut trough = Real::INFINITY;
    for i in 0..values.len() {
        while window.front().is_some_and(|&(k, _)| times[i] - times[k] > within) {
            window.pop_front();
        }
        if let Some(&(top, low)) = window.front() {
            let peak = values[top];
            let built_up = peak - low >= fraction * peak;
            if peak > floor && peak > 0.0 && built_up && values[i] <= (1.0 - fraction) * peak {
                events.push(top);
                window.clear();
                trough = Real::INFINITY;
            }
        }
        trough = trough.min(values[i]);
        while window.back().is_some_and(|&(k, _)| values[k] <= values[i]) {
            window.pop_back();
        }
        window.push_back((i, trough));
    }
    events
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

/// 95 % interval of the mean of an autocorrelated series, by non-overlapping batch means
/// (choice, docs/analysis.md): the series is cut into 32 batches; while the lag-1
/// autocorrelation of the batch means is above 2/√k (the batches are still correlated) and
/// more than 8 batches are left, neighbouring batches are merged in pairs. Then
/// mean ± t₀.₉₇₅(k−1) s_k/√k, s_k the standard deviation of the k batch means. None when the
/// series has fewer than 16 samples.
pub fn mean_ci95(values: &[Real]) -> Option<[Real; 2]> {
    let n = values.len();
    if n < 16 {
        return None;
    }
    let mean = values.iter().sum::<Real>() / n as Real;
    let mut k = 32.min(n / 2);
    let batch_means = |k: usize| -> Vec<Real> {
        (0..k)
            .map(|b| {
                let (lo, hi) = (b * n / k, (b + 1) * n / k);
                values[lo..hi].iter().sum::<Real>() / (hi - lo) as Real
            })
            .collect()
    };
    let mut means = batch_means(k);
    loop {
        let m = means.iter().sum::<Real>() / k as Real;
        let var = means.iter().map(|x| (x - m) * (x - m)).sum::<Real>();
        let lag1 = means.windows(2).map(|w| (w[0] - m) * (w[1] - m)).sum::<Real>();
        let rho = if var > 0.0 { lag1 / var } else { 0.0 };
        if rho <= 2.0 / (k as Real).sqrt() || k <= 8 {
            break;
        }
        k /= 2;
        means = batch_means(k);
    }
    let m = means.iter().sum::<Real>() / k as Real;
    let s2 = means.iter().map(|x| (x - m) * (x - m)).sum::<Real>() / (k - 1) as Real;
    let half = student_t_975(k - 1) * (s2 / k as Real).sqrt();
    Some([mean - half, mean + half])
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

    /// n samples from `from` to `to`, both included.
    fn ramp(from: Real, to: Real, n: usize) -> impl Iterator<Item = Real> {
        (0..n).map(move |k| from + (to - from) * k as Real / (n - 1) as Real)
    }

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
        assert_eq!((s.max, s.min, s.mean_peak, s.n_peaks), (3.5, 3.5, None, 0));
        assert_eq!(s.dominant_frequency, 0.0);
    }

    #[test]
    fn sine_mean_std_and_frequency() {
        let t = uniform(10_000, 1000.0);
        let v: Vec<Real> = t.iter().map(|t| 2.0 + 3.0 * (2.0 * std::f64::consts::PI * 2.5 * t).sin()).collect();
        let s = statistics(&t, &v, &PeakRule::prominence());
        assert!((s.mean - 2.0).abs() < 1e-6);
        assert!((s.std - 3.0 / 2f64.sqrt()).abs() < 1e-3);
        assert!((s.dominant_frequency - 2.5).abs() < 0.01);
        assert_eq!(s.n_peaks, 25);
        assert!((s.mean_peak.unwrap() - 5.0).abs() < 1e-3);
    }

    /// A sawtooth whose cycles build up over 0.3–0.5 s and fail at a known peak, with noise.
    fn sawtooth(rate: Real, seed: u64) -> (Vec<Real>, Vec<Real>, Vec<Real>) {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let (mut t, mut v, mut peaks) = (Vec::new(), Vec::new(), Vec::new());
        let mut time = 0.0;
        for c in 0..20 {
            let p = 8.0 + 4.0 * ((c * 7) % 5) as Real / 4.0;
            let rise = 0.3 + 0.2 * ((c * 3) % 4) as Real / 3.0;
            peaks.push(p);
            let n = (rise * rate).round() as usize;
            for k in 0..n {
                t.push(time);
                v.push(p * k as Real / (n - 1) as Real + rng.gen_range(-0.2..0.2));
                time += 1.0 / rate;
            }
        }
        t.push(time);
        v.push(0.0);
        (t, v, peaks)
    }

    #[test]
    fn failure_events_are_the_known_peaks_at_any_sample_rate() {
        for rate in [100.0, 1000.0, 10_000.0] {
            let (t, v, peaks) = sawtooth(rate, 3);
            let s = statistics(&t, &v, &PeakRule::default());
            assert_eq!(s.n_peaks, 20, "{rate} Hz");
            let expect = peaks.iter().sum::<Real>() / 20.0;
            let mean_peak = s.mean_peak.expect("the sawtooth fails");
            assert!((mean_peak - expect).abs() < 0.2, "{rate} Hz: mean peak {mean_peak} vs {expect}");
            let [lo, hi] = s.mean_peak_ci95.unwrap();
            assert!(lo < expect && expect < hi);
            let period = s.mean_failure_period.unwrap();
            assert!((period - t[t.len() - 1] / 20.0).abs() < 0.05, "period {period}");
        }
    }

    #[test]
    fn secondary_maxima_inside_a_loading_phase_are_not_failures() {
        // Each phase rises to 6, dips by 40 %, rises on to 10 and then fails: one event each.
        let rate = 1000.0;
        let mut v = Vec::new();
        for _ in 0..10 {
            v.extend(ramp(0.0, 6.0, 200));
            v.extend(ramp(6.0, 3.6, 50));
            v.extend(ramp(3.6, 10.0, 250));
        }
        v.push(0.0);
        let t = uniform(v.len(), rate);
        let s = statistics(&t, &v, &PeakRule::default());
        assert_eq!(s.n_peaks, 10);
        assert!((s.mean_peak.unwrap() - 10.0).abs() < 1e-9);
        let old = statistics(&t, &v, &PeakRule::prominence());
        assert!(old.n_peaks > 10, "the prominence rule counts the secondary maxima ({})", old.n_peaks);
    }

    #[test]
    fn a_bump_on_the_flank_of_a_drop_is_not_a_second_event() {
        // Rise to 10, fall to 4.5 (the event), bump to 6 (above the mean), fall to 0.5: one
        // event per cycle.
        let rate = 1000.0;
        let mut v = Vec::new();
        for _ in 0..5 {
            v.extend(ramp(0.0, 10.0, 300));
            v.extend(ramp(10.0, 4.5, 10));
            v.extend(ramp(4.5, 6.0, 10));
            v.extend(ramp(6.0, 0.5, 10));
        }
        let t = uniform(v.len(), rate);
        let mean = v.iter().sum::<Real>() / v.len() as Real;
        assert!(mean < 6.0, "the bump is above the mean ({mean})");
        let s = statistics(&t, &v, &PeakRule::default());
        assert_eq!(s.n_peaks, 5);
        assert!((s.mean_peak.unwrap() - 10.0).abs() < 1e-9);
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
        let s = statistics(&t, &v, &PeakRule::prominence());
        assert_eq!(s.n_peaks, 20, "one peak per cycle");
        let expect = peaks.iter().sum::<Real>() / 20.0;
        let mean_peak = s.mean_peak.expect("the sawtooth fails");
        assert!((mean_peak - expect).abs() < 0.25, "mean peak {mean_peak} vs {expect}");
        assert!((s.dominant_frequency - 2.0).abs() < 0.05);
        assert!((s.mean - expect / 2.0).abs() < 0.1);
    }

    /// AR(1) x_k = φ x_{k−1} + e_k with unit innovations: the variance of the mean of n
    /// samples is (1+φ)/((1−φ)(1−φ²)) / n for n ≫ 1/(1−φ).
    fn ar1(rng: &mut rand_chacha::ChaCha8Rng, n: usize, phi: Real) -> Vec<Real> {
        let mut x = 0.0;
        let gauss = |rng: &mut rand_chacha::ChaCha8Rng| {
            let (u, v): (Real, Real) = (rng.r#gen::<Real>().max(1e-300), rng.r#gen());
            (-2.0 * u.ln()).sqrt() * (2.0 * std::f64::consts::PI * v).cos()
        };
        for _ in 0..1000 {
            x = phi * x + gauss(rng);
        }
        (0..n)
            .map(|_| {
                x = phi * x + gauss(rng);
                x
            })
            .collect()
    }

    #[test]
    fn mean_interval_covers_the_true_mean_of_correlated_and_white_series() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        for phi in [0.0, 0.9, 0.98] {
            let n = 20_000;
            let (trials, mut covered, mut width) = (300, 0, 0.0);
            for _ in 0..trials {
                let x = ar1(&mut rng, n, phi);
                let [lo, hi] = mean_ci95(&x).unwrap();
                covered += usize::from(lo <= 0.0 && 0.0 <= hi);
                width += 0.5 * (hi - lo) / trials as Real;
            }
            let sd_mean = ((1.0 + phi) / ((1.0 - phi) * (1.0 - phi * phi)) / n as Real).sqrt();
            let coverage = covered as Real / trials as Real;
            assert!((0.90..=0.99).contains(&coverage), "φ = {phi}: coverage {coverage}");
            let ratio = width / (1.96 * sd_mean);
            assert!((0.85..1.25).contains(&ratio), "φ = {phi}: half-width {width} vs {}", 1.96 * sd_mean);
        }
        assert!(mean_ci95(&[1.0; 10]).is_none(), "too short");
    }

    #[test]
    fn window_selects_inclusive_range() {
        let t = uniform(11, 10.0);
        assert_eq!(window(&t, 0.2, 0.5), 2..6);
        assert_eq!(window(&t, 2.0, 3.0), 11..11);
    }
}
