//! Peak counting on sampled signals, the estimator behind the sampling resolution (eq 4.22)
//! and the spline sizes (eq 4.23): remove the best straight line, then count the maxima whose
//! prominence exceeds ζ = (max h − min h)/4, i.e. that rise more than ζ above the higher of
//! the two lowest points reached before a higher peak or the end on either side.

/// `y` minus its least-squares line over the sample index.
pub fn detrend(y: &[f64]) -> Vec<f64> {
    let n = y.len();
    if n < 2 {
        return vec![0.0; n];
    }
    let xm = (n - 1) as f64 / 2.0;
    let ym = y.iter().sum::<f64>() / n as f64;
    let (mut sxy, mut sxx) = (0.0, 0.0);
    for (i, v) in y.iter().enumerate() {
        let dx = i as f64 - xm;
        sxy += dx * (v - ym);
        sxx += dx * dx;
    }
    let b = sxy / sxx;
    y.iter().enumerate().map(|(i, v)| v - ym - b * (i as f64 - xm)).collect()
}

/// Prominence of the local maximum at `i`.
fn prominence(h: &[f64], i: usize) -> f64 {
    let p = h[i];
    let mut left = p;
    for k in (0..i).rev() {
        if h[k] > p {
            break;
        }
        left = left.min(h[k]);
    }
    let mut right = p;
    for &v in &h[i + 1..] {
        if v > p {
            break;
        }
        right = right.min(v);
    }
    p - left.max(right)
}

/// Maxima of `h` with prominence above `zeta` (a plateau counts once, at its first sample).
pub fn count_peaks(h: &[f64], zeta: f64) -> usize {
    let n = h.len();
    let mut count = 0;
    let mut i = 1;
    while i + 1 < n {
        if h[i] > h[i - 1] {
            // Walk a plateau to its end.
            let mut j = i;
            while j + 1 < n && h[j + 1] == h[i] {
                j += 1;
            }
            if j + 1 < n && h[j + 1] < h[i] && prominence(h, i) > zeta {
                count += 1;
            }
            i = j + 1;
        } else {
            i += 1;
        }
    }
    count
}

/// The chapter's estimator: detrend, then count peaks above a quarter of the range.
/// A signal without variation (range below `floor`) has no peaks.
pub fn peaks(y: &[f64], floor: f64) -> usize {
    let h = detrend(y);
    let (lo, hi) = h.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| (a.min(v), b.max(v)));
    if !(hi - lo > floor) {
        return 0;
    }
    count_peaks(&h, (hi - lo) / 4.0)
}

/// Forward differences of `y` (one shorter), divided by the spacing `ds`.
pub fn diff(y: &[f64], ds: f64) -> Vec<f64> {
    y.windows(2).map(|w| (w[1] - w[0]) / ds).collect()
}

/// Mode of `v`; ties go to the largest value.
pub fn mode(v: &[usize]) -> usize {
    let mut best = (0, 0);
    for &x in v {
        let c = v.iter().filter(|&&y| y == x).count();
        if c > best.0 || (c == best.0 && x > best.1) {
            best = (c, x);
        }
    }
    best.1
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sine_periods_are_counted() {
        // k full periods of a sine over a trend: k maxima of equal prominence.
        for k in 1..6 {
            let y: Vec<f64> =
                (0..=1000).map(|i| i as f64 * 0.01 + (core::f64::consts::TAU * k as f64 * i as f64 / 1000.0).sin()).collect();
            assert_eq!(peaks(&y, 1e-12), k, "{k} periods");
        }
    }

    #[test]
    fn small_bumps_are_not_peaks() {
        // One big bump and ripples below a quarter of the range.
        let y: Vec<f64> = (0..=400)
            .map(|i| {
                let x = i as f64 / 400.0;
                (-(x - 0.5).powi(2) * 50.0).exp() + 0.05 * (x * 80.0).sin()
            })
            .collect();
        assert_eq!(peaks(&y, 1e-12), 1);
        assert_eq!(peaks(&[1.0; 10], 1e-12), 0);
        assert_eq!(mode(&[1, 3, 3, 1]), 3);
        assert_eq!(mode(&[2, 2, 5]), 2);
    }

    #[test]
    fn detrend_removes_a_line() {
        let y: Vec<f64> = (0..50).map(|i| 3.0 - 0.2 * i as f64).collect();
        assert!(detrend(&y).iter().all(|v| v.abs() < 1e-12));
    }
}
