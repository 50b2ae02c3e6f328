//! Spline properties: partition of unity, endpoint interpolation, derivatives against finite
//! differences, continuity across segments, exact conversions, fits that improve with more
//! control points, and time scalings against the chain rule and limits.

use proptest::prelude::*;
use shared::spline::{
    BSpline, FitOptions, MAX_DEGREE, MAX_ORDER, MultiSegment, Quantity, TimeProfile, TimeScaling, basis_derivs, find_span, fit,
    fit_segments, min_duration,
};

/// A random clamped knot vector with sorted interior knots (some repeated up to p).
fn knots_strategy() -> impl Strategy<Value = (usize, Vec<f64>)> {
    (1usize..=5, 0usize..12).prop_flat_map(|(p, inner)| {
        (Just(p), prop::collection::vec(0.01f64..0.99, inner), prop::collection::vec(0usize..3, inner)).prop_map(
            |(p, mut u, reps)| {
                u.sort_by(|a, b| a.partial_cmp(b).unwrap());
                // Equal draws (proptest favours the range's ends) would stack multiplicities
                // beyond p: keep each value once, its repeats come from `reps`.
                u.dedup();
                let mut k = vec![0.0; p + 1];
                for (i, v) in u.iter().enumerate() {
                    for _ in 0..=(reps[i].min(p - 1)) {
                        k.push(*v);
                    }
                }
                k.extend(std::iter::repeat_n(1.0, p + 1));
                (p, k)
            },
        )
    })
}

fn spline_strategy(dim: usize) -> impl Strategy<Value = BSpline> {
    knots_strategy().prop_flat_map(move |(p, k)| {
        let n = k.len() - p - 1;
        prop::collection::vec(-2.0f64..2.0, n * dim).prop_map(move |c| BSpline::new(p, dim, k.clone(), c).unwrap())
    })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 300, ..ProptestConfig::default() })]

    #[test]
    fn basis_is_a_partition_of_unity((p, k) in knots_strategy(), s in 0.0f64..=1.0) {
        let n = k.len() - p - 1;
        let span = find_span(n, p, &k, s);
        let mut d = [[0.0; MAX_DEGREE + 1]; MAX_ORDER + 1];
        basis_derivs(span, s, p, &k, MAX_ORDER, &mut d);
        let sum: f64 = d[0][..=p].iter().sum();
        prop_assert!((sum - 1.0).abs() < 1e-12, "sum {sum}");
        prop_assert!(d[0][..=p].iter().all(|&v| v >= -1e-14));
        // Derivatives of a partition of unity sum to zero.
        for row in d.iter().take(p.min(MAX_ORDER) + 1).skip(1) {
            let ds: f64 = row[..=p].iter().sum();
            prop_assert!(ds.abs() < 1e-7 * (1.0 + row.iter().map(|v| v.abs()).sum::<f64>()), "derivative sum {ds}");
        }
    }

    #[test]
    fn clamped_spline_interpolates_its_end_control_points(sp in spline_strategy(3)) {
        let mut v = [0.0; 3];
        sp.position(0.0, &mut v);
        for j in 0..3 { prop_assert!((v[j] - sp.ctrl_point(0)[j]).abs() < 1e-12); }
        sp.position(1.0, &mut v);
        let last = sp.n_ctrl() - 1;
        for j in 0..3 { prop_assert!((v[j] - sp.ctrl_point(last)[j]).abs() < 1e-12); }
    }

    #[test]
    fn derivatives_match_finite_differences(sp in spline_strategy(2), s in 0.02f64..0.98) {
        // Stay off knots (derivatives of order ≥ p − mult jump there).
        let k = sp.knots();
        prop_assume!(k.iter().all(|&u| (u - s).abs() > 2e-3));
        let h = 1e-5;
        let mut c = [0.0; 8];
        let mut a = [0.0; 8];
        let mut b = [0.0; 8];
        let order = sp.degree().min(3);
        sp.evaluate(s, order, &mut c);
        sp.evaluate(s + h, order, &mut a);
        sp.evaluate(s - h, order, &mut b);
        for d in 1..=order {
            for j in 0..2 {
                let fd = (a[(d - 1) * 2 + j] - b[(d - 1) * 2 + j]) / (2.0 * h);
                let an = c[d * 2 + j];
                let scale = 1.0 + an.abs() + c[(d - 1) * 2 + j].abs() * 1e-3 / h;
                prop_assert!((fd - an).abs() < 1e-5 * scale, "order {d}, coord {j}: fd {fd} analytic {an}");
            }
        }
    }

    #[test]
    fn derivative_spline_equals_evaluated_derivative(sp in spline_strategy(2), s in 0.0f64..=1.0) {
        prop_assume!(sp.degree() >= 2);
        let der = sp.derivative().unwrap();
        let mut a = [0.0; 4];
        let mut b = [0.0; 2];
        sp.evaluate(s, 1, &mut a);
        der.position(s, &mut b);
        for j in 0..2 { prop_assert!((a[2 + j] - b[j]).abs() < 1e-9 * (1.0 + b[j].abs())); }
    }

    #[test]
    fn knot_insertion_does_not_change_the_curve(sp in spline_strategy(2), u in 0.05f64..0.95, s in 0.0f64..=1.0) {
        let mut sp2 = sp.clone();
        prop_assume!(sp.knots().iter().filter(|&&k| k == u).count() < sp.degree() + 1);
        sp2.insert_knot(u).unwrap();
        prop_assert_eq!(sp2.n_ctrl(), sp.n_ctrl() + 1);
        let (mut a, mut b) = ([0.0; 2], [0.0; 2]);
        sp.position(s, &mut a);
        sp2.position(s, &mut b);
        for j in 0..2 { prop_assert!((a[j] - b[j]).abs() < 1e-12); }
    }

    #[test]
    fn split_segments_and_merged_spline_equal_the_original(sp in spline_strategy(2), s in 0.0f64..=1.0) {
        let ms = MultiSegment::split(&sp, &[0.3, 0.65]).unwrap();
        prop_assert_eq!(ms.n_segments(), 3);
        let merged = ms.to_bspline().unwrap();
        let order = sp.degree().min(2);
        let (mut a, mut b, mut c) = ([0.0; 6], [0.0; 6], [0.0; 6]);
        sp.evaluate(s, order, &mut a);
        ms.evaluate(s, order, &mut b);
        merged.evaluate(s, order, &mut c);
        let on_break = (s - 0.3).abs() < 1e-9 || (s - 0.65).abs() < 1e-9;
        for i in 0..(order + 1) * 2 {
            let tol = 1e-8 * (1.0 + a[i].abs());
            if !on_break || i < 2 {
                prop_assert!((a[i] - b[i]).abs() < tol, "segments: {} vs {}", a[i], b[i]);
                prop_assert!((a[i] - c[i]).abs() < tol, "merged: {} vs {}", a[i], c[i]);
            }
        }
    }
}

fn samples(f: impl Fn(f64) -> [f64; 2], m: usize) -> (Vec<f64>, Vec<f64>) {
    let s: Vec<f64> = (0..m).map(|k| k as f64 / (m - 1) as f64).collect();
    let y = s.iter().flat_map(|&u| f(u)).collect();
    (s, y)
}

fn wiggle(u: f64) -> [f64; 2] {
    [(6.0 * u).sin() + 0.3 * (17.0 * u).cos(), u * u - (9.0 * u).sin() * 0.5]
}

#[test]
fn fit_error_falls_as_control_points_grow() {
    let (s, y) = samples(wiggle, 400);
    let mut last = f64::INFINITY;
    for n in [6, 10, 16, 24, 40, 64] {
        let (_, rep) = fit(&s, &y, 2, 3, n, FitOptions::default()).unwrap();
        assert!(rep.max_error < last, "n = {n}: {} !< {last}", rep.max_error);
        last = rep.max_error;
    }
    // Cubic convergence: 64 points resolve the wiggle to well below a millimetre-ish unit.
    assert!(last < 1e-4, "{last}");
}

#[test]
fn fit_with_fixed_endpoints_hits_them_exactly() {
    let (s, y) = samples(wiggle, 200);
    let (sp, _) = fit(&s, &y, 2, 3, 12, FitOptions { fix_endpoints: true, smoothing: 0.0 }).unwrap();
    let mut v = [0.0; 2];
    sp.position(0.0, &mut v);
    assert_eq!(v, [y[0], y[1]]);
    sp.position(1.0, &mut v);
    assert!((v[0] - y[398]).abs() < 1e-15 && (v[1] - y[399]).abs() < 1e-15);
}

#[test]
fn multi_segment_fit_is_exactly_c2_and_more_segments_fit_better() {
    let (s, y) = samples(wiggle, 500);
    let mut last = f64::INFINITY;
    for n_seg in [1, 2, 4, 8] {
        let (ms, rep) = fit_segments(&s, &y, 2, 3, n_seg, 6, 2, FitOptions::default()).unwrap();
        assert_eq!(ms.n_segments(), n_seg);
        for (q, jump) in ms.continuity_jumps(2).iter().enumerate() {
            assert!(*jump < 1e-8, "{n_seg} segments: C2 jump {jump} at break {q}");
        }
        assert!(rep.max_error < last);
        last = rep.max_error;
    }
    // C1 fits are continuous in slope but (in general) not in curvature.
    let (ms, _) = fit_segments(&s, &y, 2, 3, 4, 6, 1, FitOptions::default()).unwrap();
    assert!(ms.continuity_jumps(1).iter().all(|j| *j < 1e-8));
    assert!(ms.continuity_jumps(2).iter().any(|j| *j > 1e-6));
}

#[test]
fn underdetermined_fit_is_an_error_not_garbage() {
    let s = [0.0, 0.01, 0.02, 1.0];
    let y = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 1.0];
    let e = fit(&s, &y, 2, 3, 12, FitOptions::default()).unwrap_err();
    assert!(e.to_string().contains("underdetermined"), "{e}");
}

#[test]
fn time_scaling_chain_rule_matches_finite_differences_in_time() {
    let (s, y) = samples(wiggle, 300);
    let (sp, _) = fit(&s, &y, 2, 5, 20, FitOptions::default()).unwrap();
    for profile in [TimeProfile::Linear, TimeProfile::Quintic, TimeProfile::Trapezoid { blend_fraction: 0.2 }] {
        let ts = TimeScaling::new(profile, 3.0).unwrap();
        let h = 1e-5;
        for &t in &[0.1, 0.77, 1.5, 2.3, 2.95] {
            let (mut c, mut a, mut b) = ([0.0; 8], [0.0; 8], [0.0; 8]);
            ts.joint_state(&sp, t, 3, &mut c);
            ts.joint_state(&sp, t + h, 3, &mut a);
            ts.joint_state(&sp, t - h, 3, &mut b);
            let top = if matches!(profile, TimeProfile::Trapezoid { .. }) { 2 } else { 3 };
            for d in 1..=top {
                for j in 0..2 {
                    let fd = (a[(d - 1) * 2 + j] - b[(d - 1) * 2 + j]) / (2.0 * h);
                    let an = c[d * 2 + j];
                    assert!((fd - an).abs() < 1e-4 * (1.0 + an.abs()), "{profile:?} t={t} order {d}: fd {fd} vs {an}");
                }
            }
        }
        // Endpoints: s(0) = 0 and s(T) = 1.
        assert_eq!(ts.eval(0.0)[0], 0.0);
        assert!((ts.eval(3.0)[0] - 1.0).abs() < 1e-12);
    }
}

#[test]
fn min_duration_meets_the_limits_and_is_tight_for_acceleration() {
    let (s, y) = samples(wiggle, 300);
    let (sp, _) = fit(&s, &y, 2, 3, 16, FitOptions::default()).unwrap();
    let vmax = [1.0, 0.8];
    let amax = [3.0, 2.0];
    for profile in [TimeProfile::Linear, TimeProfile::Quintic] {
        let t = min_duration(&sp, profile, &vmax, &amax).unwrap();
        let ts = TimeScaling::new(profile, t).unwrap();
        let mut peak_v = [0.0f64; 2];
        let mut peak_a = [0.0f64; 2];
        let mut out = [0.0; 6];
        for k in 0..=20000 {
            ts.joint_state(&sp, t * k as f64 / 20000.0, 2, &mut out);
            for j in 0..2 {
                peak_v[j] = peak_v[j].max(out[2 + j].abs());
                peak_a[j] = peak_a[j].max(out[4 + j].abs());
            }
        }
        for j in 0..2 {
            assert!(peak_v[j] <= vmax[j] * (1.0 + 1e-9), "{profile:?}: velocity {} > {}", peak_v[j], vmax[j]);
            assert!(peak_a[j] <= amax[j] * (1.0 + 1e-9), "{profile:?}: acceleration {} > {}", peak_a[j], amax[j]);
        }
        // One limit is active: 2 % faster breaks something.
        let ts = TimeScaling::new(profile, t * 0.98).unwrap();
        let mut broke = false;
        for k in 0..=20000 {
            ts.joint_state(&sp, ts.duration_s * k as f64 / 20000.0, 2, &mut out);
            for j in 0..2 {
                broke |= out[2 + j].abs() > vmax[j] * 0.999 || out[4 + j].abs() > amax[j];
            }
        }
        assert!(broke, "{profile:?}: duration {t} is not tight");
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 200, ..ProptestConfig::default() })]

    /// For cubic splines under a linear profile the speed bound is the exact peak: never below
    /// a dense sample of |q'|, and not above it by more than the sampling can miss.
    #[test]
    fn cubic_speed_bound_is_exact(ctrl in prop::collection::vec(-2.0f64..2.0, 9 * 2)) {
        let sp = BSpline::new(3, 2, BSpline::uniform_knots(3, 9), ctrl).unwrap();
        let b = shared::spline::speed_bounds(&sp, TimeProfile::Linear);
        let mut peak = [0.0f64; 2];
        let mut out = [0.0; 4];
        for k in 0..=50_000 {
            sp.evaluate(k as f64 / 50_000.0, 1, &mut out);
            for j in 0..2 { peak[j] = peak[j].max(out[2 + j].abs()); }
        }
        for j in 0..2 {
            prop_assert!(b[j] >= peak[j] * (1.0 - 1e-12), "bound {} below sampled peak {}", b[j], peak[j]);
            prop_assert!(b[j] <= peak[j] * (1.0 + 1e-6) + 1e-12, "bound {} not tight vs {}", b[j], peak[j]);
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 300, ..ProptestConfig::default() })]

    /// The power form equals the B-spline (value and derivatives) everywhere, for any degree
    /// and knot multiplicity, with or without a span hint.
    #[test]
    fn piecewise_poly_equals_the_bspline(sp in spline_strategy(3), ss in prop::collection::vec(0.0f64..=1.0, 1..20)) {
        let pp = shared::spline::PiecewisePoly::from_bspline(&sp);
        let order = sp.degree().min(3);
        let (mut a, mut b, mut c) = ([0.0; 12], [0.0; 12], [0.0; 12]);
        let mut hint = 0;
        let mut sorted = ss.clone();
        sorted.sort_by(|x, y| x.partial_cmp(y).unwrap());
        for &s in ss.iter().chain(sorted.iter()) {
            // Derivatives of order ≥ p − mult jump at knots; compare away from them.
            if order > 0 && sp.knots().iter().any(|&u| (u - s).abs() < 1e-9 && u > 0.0 && u < 1.0) { continue; }
            sp.evaluate(s, order, &mut a);
            pp.evaluate(s, order, &mut b);
            pp.evaluate_hint(s, order, &mut c, &mut hint);
            for i in 0..(order + 1) * 3 {
                let tol = 1e-9 * (1.0 + a[i].abs());
                prop_assert!((a[i] - b[i]).abs() < tol, "i {i} s {s}: {} vs {}", a[i], b[i]);
                prop_assert!((a[i] - c[i]).abs() < tol, "hint, i {i} s {s}: {} vs {}", a[i], c[i]);
            }
        }
    }
}

/// Rows of control points per coordinate, as the wire carries them.
fn rows(sp: &BSpline) -> Vec<Vec<f64>> {
    let (n, d) = (sp.n_ctrl(), sp.dim());
    (0..d).map(|j| (0..n).map(|i| sp.ctrl()[i * d + j]).collect()).collect()
}

fn table(sp: &BSpline) -> shared::spline::ControlTable {
    let r = rows(sp);
    let mut t = shared::spline::ControlTable::with_capacity(sp.n_ctrl(), sp.dim());
    t.load(sp.degree(), sp.knots(), sp.n_ctrl(), sp.dim(), |j| &r[j]).unwrap();
    t
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 300, ..ProptestConfig::default() })]

    /// Span-at-a-time conversion equals the B-spline for any degree and knot multiplicity,
    /// whether the parameter jumps around or moves forward.
    #[test]
    fn control_table_equals_the_bspline(sp in spline_strategy(3), ss in prop::collection::vec(0.0f64..=1.0, 1..20)) {
        let t = table(&sp);
        let order = sp.degree().min(3);
        let (mut a, mut b) = ([0.0; 12], [0.0; 12]);
        let mut cursor = shared::spline::SpanCursor::new();
        let mut sorted = ss.clone();
        sorted.sort_by(|x, y| x.partial_cmp(y).unwrap());
        for &s in ss.iter().chain(sorted.iter()).chain([0.0, 1.0].iter()) {
            if order > 0 && sp.knots().iter().any(|&u| (u - s).abs() < 1e-9 && u > 0.0 && u < 1.0) { continue; }
            sp.evaluate(s, order, &mut a);
            t.evaluate(s, order, &mut b, &mut cursor);
            for i in 0..(order + 1) * 3 {
                prop_assert!((a[i] - b[i]).abs() < 1e-9 * (1.0 + a[i].abs()), "i {i} s {s}: {} vs {}", a[i], b[i]);
            }
        }
    }

    /// For cubics the hull-first check decides exactly as the eager table's exact check.
    #[test]
    fn control_table_limit_check_agrees_with_the_eager_check(
        ctrl in prop::collection::vec(-2.0f64..2.0, 12 * 2),
        margin in prop::collection::vec(-0.3f64..0.6, 6),
        quintic in any::<bool>(),
    ) {
        let sp = BSpline::new(3, 2, BSpline::uniform_knots(3, 12), ctrl).unwrap();
        let pp = shared::spline::PiecewisePoly::from_bspline(&sp);
        let (mut mn, mut mx, mut speed) = ([0.0; 2], [0.0; 2], [0.0; 2]);
        let profile = if quintic { TimeProfile::Quintic } else { TimeProfile::Linear };
        pp.extremes(profile, &mut mn, &mut mx, &mut speed);
        // Limits around the true extremes: some inside, some outside.
        let lower = [mn[0] - margin[0], mn[1] - margin[1]];
        let upper = [mx[0] + margin[2], mx[1] + margin[3]];
        let vmax = [speed[0] * (1.0 + margin[4]) / 2.0, speed[1] * (1.0 + margin[5]) / 2.0];
        let eager = pp.check_within(profile, 2.0, &lower, &upper, &vmax);
        let lazy = table(&sp).check_within(profile, 2.0, &lower, &upper, &vmax, &[f64::INFINITY; 2]);
        prop_assert_eq!(eager.is_ok(), lazy.is_ok(), "eager {:?} vs lazy {:?}", eager, lazy);
    }

    /// The executor's one-pass load and check (`load_screened` + `check_screened`) returns
    /// exactly what `load` + `check_within` return, limits around the curve's own extremes.
    #[test]
    fn one_pass_load_and_check_returns_what_check_within_returns(
        sp in spline_strategy(3),
        margin in prop::collection::vec(-0.2f64..0.4, 9),
        profile in 0usize..3,
    ) {
        let profile = [TimeProfile::Linear, TimeProfile::Quintic, TimeProfile::Trapezoid { blend_fraction: 0.25 }][profile];
        let pp = shared::spline::PiecewisePoly::from_bspline(&sp);
        let (mut mn, mut mx, mut speed) = ([0.0; 3], [0.0; 3], [0.0; 3]);
        pp.extremes(profile, &mut mn, &mut mx, &mut speed);
        let lower: Vec<f64> = (0..3).map(|j| mn[j] - margin[j]).collect();
        let upper: Vec<f64> = (0..3).map(|j| mx[j] + margin[3 + j]).collect();
        let vmax: Vec<f64> = (0..3).map(|j| speed[j] * (1.0 + margin[6 + j]) / 1.5).collect();
        // Acceleration limits around the curve's own peaks too (some joints pass, some fail).
        let peaks = shared::spline::accel_bounds(&sp, profile);
        let amax: Vec<f64> = (0..3).map(|j| peaks[j] / (1.5 * 1.5) * (1.0 + margin[j] - 0.1)).collect();
        let reference = table(&sp).check_within(profile, 1.5, &lower, &upper, &vmax, &amax);
        let r = rows(&sp);
        let mut t = shared::spline::ControlTable::with_capacity(sp.n_ctrl(), 3);
        let limits =
            shared::spline::ScreenLimits { profile, duration_s: 1.5, lower: &lower, upper: &upper, vmax: &vmax, amax: &amax };
        let mut screen = [shared::spline::RowScreen::default(); shared::math::MAX_DOF];
        t.load_screened(sp.degree(), sp.knots(), sp.n_ctrl(), 3, |j| &r[j], &limits, &mut screen).unwrap();
        prop_assert!(screen[..3].iter().all(|s| s.non_finite.is_none()));
        let one_pass = t.check_screened(&screen, &limits);
        prop_assert_eq!(format!("{reference:?}"), format!("{one_pass:?}"));
        // And it holds the same curve.
        let (reference_table, mut ca, mut cb, mut a, mut b) =
            (table(&sp), shared::spline::SpanCursor::new(), shared::spline::SpanCursor::new(), [0.0; 12], [0.0; 12]);
        for k in 0..=20 {
            let s = k as f64 / 20.0;
            t.evaluate(s, 3, &mut a, &mut ca);
            reference_table.evaluate(s, 3, &mut b, &mut cb);
            prop_assert!(a.iter().zip(&b).all(|(x, y)| x.to_bits() == y.to_bits()), "s {s}: {a:?} vs {b:?}");
        }
    }

    /// Any degree, either profile: what the check accepts never breaks a limit at a dense
    /// sample. What it rejects breaks it by about the reported value for p ≤ 3 under the
    /// linear profile (under the quintic, span bound × largest rate on the span is
    /// conservative where the rate changes fast, as in the planner's timing bound).
    #[test]
    fn control_table_limit_check_is_sound(sp in spline_strategy(1), lim in 0.2f64..2.5, vmax in 0.5f64..40.0, quintic in any::<bool>()) {
        let t = table(&sp);
        let profile = if quintic { TimeProfile::Quintic } else { TimeProfile::Linear };
        let ts = TimeScaling::new(profile, 1.5).unwrap();
        let (mut worst_q, mut worst_v) = (0.0f64, 0.0f64);
        let mut out = [0.0; 2];
        for k in 0..=20_000 {
            let ds = ts.eval(1.5 * k as f64 / 20_000.0);
            sp.evaluate(ds[0], 1, &mut out);
            worst_q = worst_q.max(out[0].abs());
            worst_v = worst_v.max(out[1].abs() * ds[1]);
        }
        let tight = sp.degree() <= 3 && !quintic;
        if !quintic {
            // Spans narrower than the time grid's step (knots 2e-5 apart occur) are sampled
            // on their own: under the linear profile ds/dt is the constant 1/1.5.
            for w in sp.knots().windows(2).filter(|w| w[1] > w[0]) {
                for k in 0..=64 {
                    sp.evaluate(w[0] + (w[1] - w[0]) * k as f64 / 64.0, 1, &mut out);
                    worst_q = worst_q.max(out[0].abs());
                    worst_v = worst_v.max(out[1].abs() / 1.5);
                }
            }
        }
        match t.check_within(profile, 1.5, &[-lim], &[lim], &[vmax], &[f64::INFINITY]) {
            Ok(()) => {
                prop_assert!(worst_q <= lim * (1.0 + 1e-9) && worst_v <= vmax * (1.0 + 1e-9), "accepted |q| {worst_q} (lim {lim}), speed {worst_v} (max {vmax})");
            }
            Err((_, Quantity::Acceleration, ..)) => prop_assert!(false, "no acceleration limit was given"),
            Err((_, Quantity::Speed, value, limit)) => {
                prop_assert!(value > vmax && limit == vmax);
                if tight { prop_assert!(worst_v > vmax * (1.0 - 1e-3), "rejected speed {value}, sampled {worst_v}, max {vmax}"); }
            }
            Err((_, Quantity::Position, value, limit)) => {
                prop_assert!(value.abs() > lim && limit.abs() == lim);
                if sp.degree() <= 3 { prop_assert!(worst_q > lim * (1.0 - 1e-6), "rejected |q| {value}, sampled {worst_q}, lim {lim}"); }
            }
        }
    }
}

/// Peak |q̈_j| at `n + 1` evenly spaced times over the scaling's duration.
fn dense_accel_peak(sp: &BSpline, ts: &TimeScaling, n: usize) -> Vec<f64> {
    let d = sp.dim();
    let mut peak = vec![0.0f64; d];
    let mut out = vec![0.0; 3 * d];
    for k in 0..=n {
        ts.joint_state(sp, ts.duration_s * k as f64 / n as f64, 2, &mut out);
        for j in 0..d {
            peak[j] = peak[j].max(out[2 * d + j].abs());
        }
    }
    peak
}

/// The knot-as-time bug: `min_duration` used to add the knots (values of s) to the samples of
/// τ. Under the quintic and trapezoid profiles a cubic's |q''| peaks at knots, which lie at
/// τ = σ⁻¹(knot), not at τ = knot, so the timed motion broke the acceleration limit between
/// samples.
#[test]
fn min_duration_meets_the_acceleration_limit_where_the_knots_really_are() {
    let n = 61;
    let ctrl: Vec<f64> = (0..n).map(|i| 0.4 * (i as f64 * 1.7).sin() + 0.02 * i as f64).collect();
    let sp = BSpline::new(3, 1, BSpline::uniform_knots(3, n), ctrl).unwrap();
    for profile in [TimeProfile::Quintic, TimeProfile::Trapezoid { blend_fraction: 0.3 }] {
        let t = min_duration(&sp, profile, &[f64::INFINITY], &[4.0]).unwrap();
        let peak = dense_accel_peak(&sp, &TimeScaling::new(profile, t).unwrap(), 20_000)[0];
        assert!(peak <= 4.0 * (1.0 + 1e-9), "{profile:?}: {t} s reaches {peak} rad/s² against 4.0");
    }
}

/// Splines whose velocity is continuous (interior knots of multiplicity ≤ p − 1, p ≥ 2), of
/// any shape (random knots), or long uniform cubics with many narrow spans.
fn c1_spline_strategy(dim: usize) -> impl Strategy<Value = BSpline> {
    let random = (2usize..=7, prop::collection::vec(0.01f64..0.99, 0..12), prop::collection::vec(0usize..3, 12)).prop_flat_map(
        move |(p, mut u, reps)| {
            u.sort_by(|a, b| a.partial_cmp(b).unwrap());
            u.dedup();
            let mut k = vec![0.0; p + 1];
            for (i, v) in u.iter().enumerate() {
                for _ in 0..=reps[i].min(p - 2) {
                    k.push(*v);
                }
            }
            k.extend(std::iter::repeat_n(1.0, p + 1));
            let n = k.len() - p - 1;
            prop::collection::vec(-2.0f64..2.0, n * dim).prop_map(move |c| BSpline::new(p, dim, k.clone(), c).unwrap())
        },
    );
    let long = (4usize..90).prop_flat_map(move |n| {
        prop::collection::vec(-1.0f64..1.0, n * dim)
            .prop_map(move |c| BSpline::new(3, dim, BSpline::uniform_knots(3, n), c).unwrap())
    });
    prop_oneof![random, long]
}

fn profile_strategy() -> impl Strategy<Value = TimeProfile> {
    prop_oneof![
        Just(TimeProfile::Linear),
        Just(TimeProfile::Quintic),
        (0.02f64..=0.5).prop_map(|f| TimeProfile::Trapezoid { blend_fraction: f }),
    ]
}

/// τ where σ(τ) = s, by bisection on the profile's own σ (independent of the library's
/// inverse).
fn tau_by_bisection(profile: TimeProfile, s: f64) -> f64 {
    let (mut lo, mut hi) = (0.0f64, 1.0f64);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if mid <= lo || mid >= hi {
            break;
        }
        if profile.eval(mid)[0] < s { lo = mid } else { hi = mid }
    }
    0.5 * (lo + hi)
}

/// Points of τ a scan visits: `n + 1` evenly spaced; 64 across every knot span's τ-range
/// (narrow spans of high degree have narrow peaks); and just before and after every interior
/// knot's τ (a cubic's |q''| peaks at knots; q'' may jump there) and the trapezoid's phase
/// changes (σ'' jumps there).
fn scan_taus(sp: &BSpline, profile: TimeProfile, n: usize) -> Vec<f64> {
    let mut taus: Vec<f64> = (0..=n).map(|k| k as f64 / n as f64).collect();
    let mut knots: Vec<f64> = sp.knots().to_vec();
    knots.dedup();
    let at: Vec<f64> = knots.iter().map(|&u| tau_by_bisection(profile, u)).collect();
    for w in at.windows(2) {
        taus.extend((1..64).map(|k| w[0] + (w[1] - w[0]) * k as f64 / 64.0));
    }
    let mut edges: Vec<f64> = at[1..at.len() - 1].to_vec();
    if let TimeProfile::Trapezoid { blend_fraction: f } = profile {
        edges.extend([f, 1.0 - f]);
    }
    for t in edges {
        taus.extend([t - 1e-12, t, t + 1e-12]);
    }
    taus
}

/// Peak |q̈_j| · T² (a quantity of τ alone: q̈ = g''(τ)/T²) over [`scan_taus`], refined around
/// the scan's best points by golden-section search (on one side of the trapezoid's phase
/// changes, where σ'' jumps), through the B-spline and the chain rule.
fn refined_accel_peak(sp: &BSpline, profile: TimeProfile, n: usize) -> Vec<f64> {
    let d = sp.dim();
    let ts = TimeScaling::new(profile, 1.0).unwrap();
    let mut out = vec![0.0; 3 * d];
    let mut at = |tau: f64, j: usize| {
        ts.joint_state(sp, tau.clamp(0.0, 1.0), 2, &mut out);
        out[2 * d + j].abs()
    };
    let mut breaks = vec![0.0, 1.0];
    if let TimeProfile::Trapezoid { blend_fraction: f } = profile {
        breaks.extend([f, 1.0 - f]);
    }
    let mut taus = scan_taus(sp, profile, n);
    taus.sort_by(|a, b| a.partial_cmp(b).unwrap());
    (0..d)
        .map(|j| {
            let vals: Vec<f64> = taus.iter().map(|&t| at(t, j)).collect();
            let mut best = vals.iter().copied().fold(0.0, f64::max);
            let mut order: Vec<usize> = (0..taus.len()).collect();
            order.sort_by(|&a, &b| vals[b].partial_cmp(&vals[a]).unwrap());
            // Between the neighbours of each of the best points.
            for &k in order.iter().take(16) {
                let c = taus[k];
                let (mut lo, mut hi) = (taus[k.saturating_sub(1)], taus[(k + 1).min(taus.len() - 1)]);
                for &b in &breaks {
                    if b > lo && b < hi {
                        if c < b { hi = b - 1e-15 } else { lo = b + 1e-15 }
                    }
                }
                let g = 0.5 * (5f64.sqrt() - 1.0);
                let (mut x1, mut x2) = (hi - g * (hi - lo), lo + g * (hi - lo));
                let (mut f1, mut f2) = (at(x1, j), at(x2, j));
                for _ in 0..80 {
                    if f1 > f2 {
                        hi = x2;
                        (x2, f2) = (x1, f1);
                        x1 = hi - g * (hi - lo);
                        f1 = at(x1, j);
                    } else {
                        lo = x1;
                        (x1, f1) = (x2, f2);
                        x2 = lo + g * (hi - lo);
                        f2 = at(x2, j);
                    }
                }
                best = best.max(f1).max(f2);
            }
            best
        })
        .collect()
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 400, ..ProptestConfig::default() })]

    /// The acceleration bound against an independent reference (B-spline evaluation, chain
    /// rule, a dense grid in τ with the knots' times, refined by golden-section search): never
    /// below it, and not above it by more than 1e-9 relative (measured over 400 cases: from
    /// −8e-13 to +3.1e-12).
    #[test]
    fn acceleration_bound_is_exact(sp in c1_spline_strategy(2), profile in profile_strategy()) {
        let bound = shared::spline::accel_bounds(&sp, profile);
        let reference = refined_accel_peak(&sp, profile, 4000);
        for j in 0..2 {
            let (b, r) = (bound[j], reference[j]);
            prop_assert!(b >= r * (1.0 - 1e-9) - 1e-12, "joint {j}: bound {b} below the reference {r}");
            prop_assert!(b <= r * (1.0 + 1e-9) + 1e-12, "joint {j}: bound {b} not tight vs the reference {r} ({:.2e})", b / r - 1.0);
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    /// The duration from `min_duration` keeps every limit at 20 000 points of a dense scan
    /// (to 1e-9 relative), for random splines, profiles and limits; and the planner's wire
    /// check and the executor's check accept the trajectory.
    #[test]
    fn min_duration_keeps_speed_and_acceleration_limits(
        sp in c1_spline_strategy(2),
        profile in profile_strategy(),
        vmax in prop::collection::vec(prop_oneof![Just(f64::INFINITY), 0.1f64..10.0], 2),
        amax in prop::collection::vec(prop_oneof![Just(f64::INFINITY), 0.1f64..50.0], 2),
    ) {
        let t = min_duration(&sp, profile, &vmax, &amax).unwrap();
        prop_assume!(t > 0.0);
        let ts = TimeScaling::new(profile, t).unwrap();
        let mut out = [0.0; 6];
        for k in 0..=20_000 {
            ts.joint_state(&sp, t * k as f64 / 20_000.0, 2, &mut out);
            for j in 0..2 {
                prop_assert!(out[2 + j].abs() <= vmax[j] * (1.0 + 1e-9), "joint {j}: speed {} > {}", out[2 + j], vmax[j]);
                prop_assert!(out[4 + j].abs() <= amax[j] * (1.0 + 1e-9), "joint {j}: acceleration {} > {} at {} s of {t}", out[4 + j], amax[j], t * k as f64 / 20_000.0);
            }
        }
        let slack = |v: &[f64]| [v[0] * (1.0 + 1e-9), v[1] * (1.0 + 1e-9)];
        let r = table(&sp).check_within(profile, t, &[-1e9; 2], &[1e9; 2], &slack(&vmax), &slack(&amax));
        prop_assert!(r.is_ok(), "the executor's check refuses what min_duration timed: {r:?}");
    }

}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    /// The duration is within a factor 1.001 of the true minimum under acceleration limits
    /// alone, found by bisection on T against a dense scan (20 000 points and the knots'
    /// times). Measured: at most 9e-5 above it, all of it what the scan misses between its
    /// points (the bound itself is within 3e-12 of the refined peak above).
    #[test]
    fn min_duration_is_close_to_the_dense_minimum(
        sp in c1_spline_strategy(1),
        profile in profile_strategy(),
        amax in 0.1f64..50.0,
    ) {
        let t = min_duration(&sp, profile, &[f64::INFINITY], &[amax]).unwrap();
        prop_assume!(t > 0.0);
        let taus = scan_taus(&sp, profile, 20_000);
        let mut out = [0.0; 3];
        let mut ok = |tt: f64| {
            let ts = TimeScaling::new(profile, tt).unwrap();
            taus.iter().all(|&tau| {
                ts.joint_state(&sp, tau.clamp(0.0, 1.0) * tt, 2, &mut out);
                out[2].abs() <= amax
            })
        };
        prop_assert!(ok(t * (1.0 + 1e-9)));
        let (mut lo, mut hi) = (t / 2.0, t * (1.0 + 1e-9));
        prop_assume!(!ok(lo));
        for _ in 0..40 {
            let mid = 0.5 * (lo + hi);
            if ok(mid) { hi = mid } else { lo = mid }
        }
        prop_assert!(t <= hi * 1.001, "{t} s vs the dense minimum {hi} s ({:.2e})", t / hi - 1.0);
    }
}

fn joint_limits(velocity: f64, acceleration: f64) -> shared::kinematics::JointLimits {
    shared::kinematics::JointLimits { lower: -1e9, upper: 1e9, velocity, acceleration, effort: f64::INFINITY }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    /// Planner and executor agree on accelerations: what `min_duration` times, the wire
    /// message's check and the executor's `ControlTable` check accept; 1 % faster than that
    /// acceleration-limited minimum both refuse, naming a joint that breaks its limit, its
    /// peak and the limit — and the independent reference (refined scan) breaks it there.
    #[test]
    fn acceleration_checks_accept_the_planners_timing_and_refuse_one_percent_faster(
        sp in c1_spline_strategy(2),
        profile in profile_strategy(),
        amax in prop::collection::vec(0.1f64..50.0, 2),
        vfactor in prop_oneof![Just(f64::INFINITY), 1.01f64..3.0],
    ) {
        let speed = shared::spline::speed_bounds(&sp, profile);
        // Speed limits that leave the acceleration in charge (or none).
        let t_acc = min_duration(&sp, profile, &[f64::INFINITY; 2], &amax).unwrap();
        prop_assume!(t_acc > 1e-6);
        let vmax: Vec<f64> = speed.iter().map(|v| if vfactor.is_finite() { (v / t_acc * vfactor).max(1e-9) } else { f64::INFINITY }).collect();
        let md = shared::spline::min_duration_detail(&sp, profile, &vmax, &amax).unwrap();
        prop_assert!(matches!(md.set_by, Some((_, Quantity::Acceleration))), "{:?}", md);
        prop_assert!((md.duration_s - t_acc).abs() <= 1e-12 * t_acc);
        let limits = [joint_limits(vmax[0], amax[0]), joint_limits(vmax[1], amax[1])];
        let check = |t: f64| {
            let mut msg = shared::msg::Trajectory::boxed();
            msg.fill(&sp, &["a", "b"], TimeScaling::new(profile, t).unwrap(), shared::msg::StartPolicy::Now).unwrap();
            let wire = msg.check_limits(&limits);
            let slack = |v: &[f64]| [v[0] * (1.0 + 1e-9), v[1] * (1.0 + 1e-9)];
            let exec = table(&sp).check_within(profile, t, &[-1e9; 2], &[1e9; 2], &slack(&vmax), &slack(&amax));
            (wire, exec)
        };
        let (wire, exec) = check(t_acc);
        prop_assert!(wire.is_ok() && exec.is_ok(), "timed by min_duration, refused: wire {wire:?}, executor {exec:?}");
        let fast = 0.99 * t_acc;
        let (wire, exec) = check(fast);
        let peak: Vec<f64> = refined_accel_peak(&sp, profile, 4000).iter().map(|a| a / (fast * fast)).collect();
        let w = wire.expect_err("the wire check accepted 1 % too fast");
        prop_assert_eq!(w.kind, shared::msg::LimitKind::Acceleration);
        prop_assert_eq!(w.limit, amax[w.joint]);
        prop_assert!(w.value > amax[w.joint] && w.value >= peak[w.joint] * (1.0 - 1e-9), "{w:?} vs dense {peak:?}");
        let (j, what, value, limit) = exec.expect_err("the executor's check accepted 1 % too fast");
        prop_assert_eq!(what, Quantity::Acceleration);
        prop_assert_eq!(limit, amax[j] * (1.0 + 1e-9));
        // The reported value is the exact peak of the first span that breaks the limit.
        prop_assert!(value > limit && value <= w.value.max(peak[j]) * (1.0 + 1e-9), "executor {value} vs wire {w:?}, dense {peak:?}");
        let fastest = 0.99f64.powi(-2);
        prop_assert!(peak.iter().zip(&amax).any(|(p, a)| *p > a * fastest * (1.0 - 1e-9)), "reference {peak:?} vs {amax:?}");
    }
}

/// A velocity jump (a cubic's triple knot at a corner) is an infinite acceleration: no
/// duration meets a finite limit, both checks refuse it, and without a limit nothing changes.
#[test]
fn a_velocity_jump_breaks_any_acceleration_limit() {
    let knots = vec![0.0, 0.0, 0.0, 0.0, 0.5, 0.5, 0.5, 1.0, 1.0, 1.0, 1.0];
    let ctrl = vec![0.0, 0.1, 0.2, 0.3, 0.2, 0.1, 0.0];
    let sp = BSpline::new(3, 1, knots, ctrl).unwrap();
    let e = min_duration(&sp, TimeProfile::Quintic, &[1.0], &[100.0]).unwrap_err();
    assert!(e.to_string().contains("velocity jumps"), "{e}");
    let t = min_duration(&sp, TimeProfile::Quintic, &[1.0], &[f64::INFINITY]).unwrap();
    let r = table(&sp).check_within(TimeProfile::Quintic, t * 10.0, &[-1.0], &[1.0], &[1.0], &[100.0]);
    assert!(matches!(r, Err((0, Quantity::Acceleration, v, _)) if v == f64::INFINITY), "{r:?}");
    assert!(table(&sp).check_within(TimeProfile::Quintic, t, &[-1.0], &[1.0], &[1.0 + 1e-9], &[f64::INFINITY]).is_ok());
    let mut msg = shared::msg::Trajectory::boxed();
    msg.fill(&sp, &["a"], TimeScaling::new(TimeProfile::Quintic, t * 10.0).unwrap(), shared::msg::StartPolicy::Now).unwrap();
    let v = msg.check_limits(&[joint_limits(1.0, 100.0)]).unwrap_err();
    assert_eq!((v.kind, v.value), (shared::msg::LimitKind::Acceleration, f64::INFINITY));
    assert_eq!(v.event_code(), shared::msg::event_code::ACCELERATION_LIMIT);
}
