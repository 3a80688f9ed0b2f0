//! Integration tests of the CPU batch engine ([`sphspline::cpu`]): every
//! sample of a random mixed batch equals [`SphereBSpline::eval`] of the same
//! curve at the parameter the test computes itself, padding is zero,
//! ill-posed samples are flagged (and only those), the iteration cap is
//! reported, sub-ranges reproduce the full result, and batched averages
//! equal [`weighted_average`] and satisfy the critical-point condition.

use crate::curve_support;
use crate::support;

use curve_support as cs;
use sphspline::batch::{AverageBatch, CurveBatch, Status};
use sphspline::cpu::{
    evaluate_averages, evaluate_curve_range, evaluate_curves, evaluate_sample, CHUNK,
};
use sphspline::{weighted_average, Iteration, SphereBSpline};
use support::{angle, norm, Gen};

/// One curve of a test batch, with the reference curve built from the same
/// control points and knots.
struct Entry {
    curve: SphereBSpline,
    dim: usize,
    even: usize,
    label: String,
}

/// `t_j = lo + (hi - lo) j / (count - 1)` (one sample: `lo`), as the batch
/// documents it, computed here.
fn even_t((lo, hi): (f64, f64), j: usize, count: usize) -> f64 {
    if count == 1 {
        lo
    } else {
        lo + (hi - lo) * j as f64 / (count - 1) as f64
    }
}

/// Adds `count` random curves to `batch` (S^2 and S^3, degrees 1..=5,
/// clamped uniform, random clamped with repeated knots, or unclamped knots;
/// points in a cap of up to 45 degrees or a random walk).
fn add_random_curves(
    g: &mut Gen,
    batch: &mut CurveBatch,
    entries: &mut Vec<Entry>,
    count: usize,
    evens: &[usize],
) {
    for c in 0..count {
        let dim = if g.uniform(0.0, 1.0) < 0.5 { 3 } else { 4 };
        let degree = g.int(1, 5);
        let n = degree + 1 + g.int(0, 8);
        let pts = if c % 2 == 0 {
            let r = g.uniform(10.0, 45.0).to_radians();
            g.cap(dim, n, r).1
        } else {
            cs::walk(g, dim, n, cs::safe_step(degree, 60f64.to_radians()))
        };
        let (knots, kind) = match c % 3 {
            0 => (None, "clamped uniform"),
            1 => (
                Some(cs::random_clamped(g, n, degree, 0.3, degree)),
                "random clamped",
            ),
            _ => (Some(cs::random_unclamped(g, n, degree)), "unclamped"),
        };
        let even = evens[g.int(0, evens.len() - 1)];
        let index = batch.push_curve(&pts, degree, knots.clone(), even).unwrap();
        entries.push(Entry {
            curve: SphereBSpline::new(&pts, degree, knots).unwrap(),
            dim,
            even,
            label: format!(
                "curve {index}: S^{} degree {degree}, {n} points, {kind} knots",
                dim - 1
            ),
        });
    }
}

/// The (curve, t) each output sample should be, computed from the entries:
/// evenly spaced samples curve after curve, then the explicit pairs.
fn expected_params(entries: &[Entry], pairs: &[(usize, f64)]) -> Vec<(usize, f64)> {
    let mut out = Vec::new();
    for (c, e) in entries.iter().enumerate() {
        for j in 0..e.even {
            out.push((c, even_t(e.curve.domain(), j, e.even)));
        }
    }
    out.extend_from_slice(pairs);
    out
}

/// Checks one output sample against the reference curve; returns the angle.
#[track_caller]
fn check_sample(entry: &Entry, t: f64, got: &[f64; 4], ctx: &str) -> f64 {
    let want = entry.curve.eval(t).unwrap();
    let e = angle(&got[..entry.dim], &want);
    assert!(
        e <= 1e-15,
        "{ctx} ({}) t = {t}: {e:e} rad from SphereBSpline::eval",
        entry.label
    );
    assert!(
        got[entry.dim..].iter().all(|&x| x == 0.0),
        "{ctx}: padding {got:?}"
    );
    assert!(
        (norm(&got[..entry.dim]) - 1.0).abs() < 4e-16,
        "{ctx}: not a unit vector {got:?}"
    );
    e
}

/// A mixed batch: random curves with evenly spaced samples, then explicit
/// pairs: random ones, domain ends and knots, and runs on one curve with
/// shuffled parameters (far-apart neighbours).
fn mixed_batch(
    seed: u64,
    curves: usize,
    evens: &[usize],
) -> (CurveBatch, Vec<Entry>, Vec<(usize, f64)>) {
    let mut g = Gen::new(seed);
    let mut batch = CurveBatch::new();
    let mut entries = Vec::new();
    add_random_curves(&mut g, &mut batch, &mut entries, curves, evens);
    assert_eq!(batch.curves.len(), entries.len());
    let mut pairs = Vec::new();
    for _ in 0..200 {
        let c = g.int(0, curves - 1);
        let (lo, hi) = entries[c].curve.domain();
        pairs.push((c, g.uniform(lo, hi)));
    }
    for (c, e) in entries.iter().enumerate() {
        let (lo, hi) = e.curve.domain();
        pairs.push((c, lo));
        pairs.push((c, hi));
        for &u in e.curve.knots().knots() {
            if u >= lo && u <= hi {
                pairs.push((c, u));
            }
        }
    }
    for _ in 0..10 {
        let c = g.int(0, curves - 1);
        let (lo, hi) = entries[c].curve.domain();
        for _ in 0..8 {
            pairs.push((c, g.uniform(lo, hi)));
        }
    }
    for &(c, t) in &pairs {
        batch.push_sample(c as u32, t).unwrap();
    }
    (batch, entries, pairs)
}

#[test]
fn mixed_batch_matches_curve_evaluation() {
    let (batch, entries, pairs) = mixed_batch(71, 40, &[0, 1, 2, 3, 7, 50, 120]);
    let want = expected_params(&entries, &pairs);
    assert_eq!(batch.len(), want.len());
    let out = evaluate_curves(&batch, &Iteration::default());
    assert_eq!(out.len(), want.len());
    let mut worst = (0.0f64, String::new());
    let mut its = 0u64;
    for (i, &(c, t)) in want.iter().enumerate() {
        let (bc, bt) = batch.sample(i);
        assert_eq!(bc as usize, c, "sample {i}: curve");
        assert!(
            (bt - t).abs() <= 4.0 * f64::EPSILON * t.abs().max(1.0),
            "sample {i}: t = {bt}, want {t}"
        );
        assert_eq!(
            out.status[i],
            Status::Converged,
            "sample {i} ({})",
            entries[c].label
        );
        let e = check_sample(&entries[c], bt, &out.points[i], &format!("sample {i}"));
        if e > worst.0 || worst.1.is_empty() {
            worst = (e, format!("sample {i}, {} t = {bt}", entries[c].label));
        }
        its += out.iterations[i] as u64;
        assert!(
            out.iterations[i] < 50,
            "sample {i}: {} iterations",
            out.iterations[i]
        );
    }
    println!(
        "mixed batch of {} samples: worst {:e} rad ({}); mean iterations {:.2}",
        out.len(),
        worst.0,
        worst.1,
        its as f64 / out.len() as f64
    );
}

#[test]
fn single_samples_match_the_batch() {
    let (batch, entries, pairs) = mixed_batch(72, 12, &[0, 5, 20]);
    let want = expected_params(&entries, &pairs);
    let params = Iteration::default();
    let out = evaluate_curves(&batch, &params);
    for (i, &(c, _)) in want.iter().enumerate() {
        let t = batch.sample(i).1;
        let (p, s, _) = evaluate_sample(&batch, i, None, &params);
        assert_eq!(s, Status::Converged);
        check_sample(&entries[c], t, &p, &format!("evaluate_sample {i}"));
        // A warm start from anywhere on the sphere gives the same sample.
        let mut g = Gen::new(i as u64);
        let mut w = [0.0; 4];
        w[..entries[c].dim].copy_from_slice(&g.unit(entries[c].dim));
        let (q, s, _) = evaluate_sample(&batch, i, Some(&w), &params);
        assert_eq!(s, Status::Converged);
        check_sample(
            &entries[c],
            t,
            &q,
            &format!("evaluate_sample {i} warm from {w:?}"),
        );
        assert!(angle(&p, &out.points[i]) <= 1e-15);
    }
}

#[test]
fn ill_posed_samples_are_flagged_and_zero() {
    let mut g = Gen::new(73);
    let mut batch = CurveBatch::new();
    let mut entries = Vec::new();
    add_random_curves(&mut g, &mut batch, &mut entries, 3, &[9]);
    // Degree 1 through b, a, -a, c: the middle span [1/3, 2/3] blends an
    // antipodal pair. push_curve does not check hemispheres.
    let a = g.unit(3);
    let minus_a: Vec<f64> = a.iter().map(|x| -x).collect();
    let b = cs::exp_at(
        &a,
        &g.tangent(&a).iter().map(|x| 0.5 * x).collect::<Vec<_>>(),
    );
    let c = cs::exp_at(
        &minus_a,
        &g.tangent(&minus_a)
            .iter()
            .map(|x| 0.5 * x)
            .collect::<Vec<_>>(),
    );
    let bad_pts = [b.clone(), a.clone(), minus_a.clone(), c.clone()];
    assert!(
        SphereBSpline::new(&bad_pts, 1, None).is_err(),
        "the reference rejects this curve"
    );
    let bad = batch.push_curve(&bad_pts, 1, None, 13).unwrap() as usize;
    add_random_curves(&mut g, &mut batch, &mut entries, 2, &[9]);
    let pair_ts = [0.1, 0.34, 0.5, 0.6, 0.9, 1.0 / 3.0, 2.0 / 3.0];
    for &t in &pair_ts {
        batch.push_sample(bad as u32, t).unwrap();
    }
    batch.push_sample(4, entries[3].curve.domain().0).unwrap();
    let out = evaluate_curves(&batch, &Iteration::default());
    // The knots of the bad curve, computed here.
    let u = cs::clamped_uniform(4, 1, 0.0, 1.0);
    let (lo_bad, hi_bad) = (u[2], u[3]);
    let mut bad_seen = 0;
    let entry_of = |c: usize| if c < bad { c } else { c - 1 };
    for i in 0..batch.len() {
        let (ci, t) = batch.sample(i);
        let ci = ci as usize;
        if ci == bad {
            let ill = t > lo_bad && t < hi_bad;
            if ill {
                bad_seen += 1;
                assert_eq!(out.status[i], Status::IllPosed, "sample {i} t = {t}");
                assert_eq!(
                    out.points[i], [0.0; 4],
                    "sample {i} t = {t}: ill-posed points are zero"
                );
                assert_eq!(out.iterations[i], 0);
            } else {
                assert_eq!(out.status[i], Status::Converged, "sample {i} t = {t}");
                // Outside the bad span it is slerp along the good ones; at
                // its ends exactly a (t = 1/3) and -a (t = 2/3).
                let s = cs::span_of(&u, 1, t);
                let tau = (t - u[s]) / (u[s + 1] - u[s]);
                let (p, q) = (&bad_pts[s - 1], &bad_pts[s]);
                let th = angle(p, q);
                let want: Vec<f64> = p
                    .iter()
                    .zip(q)
                    .map(|(x, y)| (((1.0 - tau) * th).sin() * x + (tau * th).sin() * y) / th.sin())
                    .collect();
                let e = angle(&out.points[i][..3], &want);
                assert!(e <= 2e-15, "sample {i} t = {t}: {e:e} rad from slerp");
            }
        } else {
            assert_eq!(out.status[i], Status::Converged, "sample {i} of curve {ci}");
            check_sample(
                &entries[entry_of(ci)],
                t,
                &out.points[i],
                &format!("sample {i}"),
            );
        }
    }
    // 13 even samples t = j/12: j = 5, 6, 7 lie inside; 3 pairs do too.
    assert_eq!(bad_seen, 3 + 3);
}

/// Wide curves (spans up to about 90 degrees), clamped uniform knots,
/// degree 2 to 5, evenly spaced samples.
fn wide_batch(seed: u64) -> (CurveBatch, Vec<Entry>) {
    let mut g = Gen::new(seed);
    let mut batch = CurveBatch::new();
    let mut entries = Vec::new();
    for c in 0..10 {
        let dim = 3 + c % 2;
        let degree = 2 + c % 4;
        let n = degree + 3;
        let pts = g.cap(dim, n, 45f64.to_radians()).1;
        batch.push_curve(&pts, degree, None, 40).unwrap();
        entries.push(Entry {
            curve: SphereBSpline::new(&pts, degree, None).unwrap(),
            dim,
            even: 40,
            label: format!("S^{} degree {degree}", dim - 1),
        });
    }
    (batch, entries)
}

#[test]
fn iteration_cap_gives_not_converged() {
    let (batch, entries) = wide_batch(74);
    let capped = Iteration {
        max_iterations: 1,
        ..Iteration::default()
    };
    let out = evaluate_curves(&batch, &capped);
    let full = evaluate_curves(&batch, &Iteration::default());
    let mut not_converged = 0;
    for i in 0..batch.len() {
        let (c, t) = batch.sample(i);
        let entry = &entries[c as usize];
        let (lo, hi) = entry.curve.domain();
        assert_eq!(full.status[i], Status::Converged, "sample {i}");
        check_sample(entry, t, &full.points[i], &format!("sample {i} uncapped"));
        let p = &out.points[i][..entry.dim];
        assert!(
            (norm(p) - 1.0).abs() < 4e-16,
            "sample {i}: the last iterate is a unit vector"
        );
        // Where the start (the normalised Euclidean mean) is already the
        // answer, no iteration is needed: one point of non-zero weight (the
        // clamped ends), or two of equal weight (the midpoint of the arc).
        let w: Vec<f64> = cs::basis_all(entry.curve.knots().knots(), entry.curve.degree(), t)
            .into_iter()
            .filter(|&x| x != 0.0)
            .collect();
        let exact_start = w.len() == 1 || (w.len() == 2 && (w[0] - w[1]).abs() < 1e-12);
        if exact_start {
            assert!(
                w.len() == 2 || t == lo || t == hi,
                "sample {i} t = {t}: weights {w:?}"
            );
            assert_eq!(
                out.status[i],
                Status::Converged,
                "sample {i} t = {t}, weights {w:?}"
            );
            assert_eq!(out.iterations[i], 0);
            check_sample(entry, t, &out.points[i], &format!("sample {i} capped"));
        } else {
            assert_eq!(
                out.status[i],
                Status::NotConverged,
                "sample {i} t = {t} ({}), weights {w:?}",
                entry.label
            );
            assert!(
                (1..=2).contains(&out.iterations[i]),
                "sample {i}: {} iterations",
                out.iterations[i]
            );
            // One Newton step from a fair start lands near the answer.
            let e = angle(p, &entry.curve.eval(t).unwrap());
            assert!(
                e > 0.0 && e < 0.05,
                "sample {i}: last iterate {e:e} rad from the answer"
            );
            not_converged += 1;
        }
    }
    assert!(
        not_converged >= 10 * 30,
        "only {not_converged} samples hit the cap"
    );
    println!(
        "iteration cap 1: {not_converged} of {} samples not converged",
        batch.len()
    );
}

#[test]
fn sub_ranges_reproduce_the_full_result() {
    let (batch, entries, _) = mixed_batch(75, 30, &[100, 250, 400]);
    assert!(batch.len() > 2 * CHUNK + 100, "{} samples", batch.len());
    let params = Iteration::default();
    let full = evaluate_curves(&batch, &params);
    let len = batch.len();
    // Ranges starting on a chunk boundary of the full run see the same
    // chunks, so the same warm starts: bit-for-bit equal.
    for r in [
        0..len,
        CHUNK..len,
        CHUNK..2 * CHUNK,
        0..CHUNK + 17,
        2 * CHUNK..len,
    ] {
        let part = evaluate_curve_range(&batch, r.clone(), &params);
        assert_eq!(part.len(), r.len());
        assert_eq!(part.points[..], full.points[r.clone()], "range {r:?}");
        assert_eq!(part.status[..], full.status[r.clone()], "range {r:?}");
        assert_eq!(
            part.iterations[..],
            full.iterations[r.clone()],
            "range {r:?}"
        );
    }
    // Other ranges start elsewhere (a cold first sample): equal to rounding.
    let mut g = Gen::new(76);
    let mut worst = 0.0f64;
    for _ in 0..12 {
        let a = g.int(0, len - 1);
        let b = g.int(a, len);
        let part = evaluate_curve_range(&batch, a..b, &params);
        assert_eq!(part.len(), b - a);
        for k in 0..b - a {
            let i = a + k;
            assert_eq!(part.status[k], full.status[i]);
            let e = angle(&part.points[k], &full.points[i]);
            assert!(
                e <= 1e-15,
                "range {a}..{b}, sample {i}: {e:e} rad from the full run"
            );
            let c = batch.sample(i).0 as usize;
            assert!(part.points[k][entries[c].dim..].iter().all(|&x| x == 0.0));
            worst = worst.max(e);
        }
    }
    assert!(evaluate_curve_range(&batch, 7..7, &params).is_empty());
    println!("sub-ranges: worst {worst:e} rad from the full run");
}

#[test]
fn batched_averages_equal_weighted_average() {
    let mut g = Gen::new(77);
    let mut batch = AverageBatch::new();
    let mut sets = Vec::new();
    for s in 0..300 {
        let dim = 3 + s % 2;
        let n = g.int(1, 8);
        let r = g.uniform(1.0, 80.0).to_radians();
        let pts = g.cap(dim, n, r).1;
        let mut w = g.weights(n);
        if n > 1 && s % 5 == 0 {
            w[g.int(0, n - 1)] = 0.0;
        }
        batch.push(&pts, &w).unwrap();
        sets.push((pts, w));
    }
    // Ill-posed sets, and an antipodal point of zero weight (ignored).
    let a = g.unit(3);
    let minus_a: Vec<f64> = a.iter().map(|x| -x).collect();
    let ill_pair = batch
        .push(&[a.clone(), minus_a.clone()], &[1.0, 1.0])
        .unwrap() as usize;
    let k = 1.0 / 3f64.sqrt();
    let tet = [[k, k, k], [k, -k, -k], [-k, k, -k], [-k, -k, k]];
    let ill_tet = batch.push(&tet, &[1.0, 2.0, 3.0, 4.0]).unwrap() as usize;
    let q = [0.5, 0.5, 0.5, 0.5];
    let ill_quat = batch
        .push(&[q, [-0.5, -0.5, -0.5, -0.5]], &[0.3, 0.7])
        .unwrap() as usize;
    let ignored = batch
        .push(&[a.clone(), minus_a.clone()], &[1.0, 0.0])
        .unwrap() as usize;
    let out = evaluate_averages(&batch, &Iteration::default());
    assert_eq!(out.len(), sets.len() + 4);
    let (mut wa, mut wg) = (0.0f64, 0.0f64);
    for (i, (pts, w)) in sets.iter().enumerate() {
        let dim = pts[0].len();
        assert_eq!(out.status[i], Status::Converged, "set {i}");
        let got = &out.points[i][..dim];
        assert!(
            out.points[i][dim..].iter().all(|&x| x == 0.0),
            "set {i}: padding"
        );
        let want = weighted_average(pts, w, &Iteration::default()).unwrap();
        let e = angle(got, &want.point);
        assert!(e <= 1e-15, "set {i}: {e:e} rad from weighted_average");
        let total: f64 = w.iter().sum();
        let wn: Vec<f64> = w.iter().map(|x| x / total).collect();
        let r = cs::gradient_norm(pts, &wn, got);
        assert!(r <= 2e-15, "set {i}: |sum w l_q(p)| = {r:e}");
        wa = wa.max(e);
        wg = wg.max(r);
    }
    for i in [ill_pair, ill_tet, ill_quat] {
        assert_eq!(out.status[i], Status::IllPosed, "set {i}");
        assert_eq!(out.points[i], [0.0; 4], "set {i}");
        assert_eq!(out.iterations[i], 0);
    }
    assert_eq!(out.status[ignored], Status::Converged);
    assert!(angle(&out.points[ignored][..3], &a) <= 1e-16);
    println!("averages: worst {wa:e} rad from weighted_average, worst |sum w l_q(p)| {wg:e}");
}

/// Explicit pairs of one curve in a row warm-start each other. A curve
/// round the equator through 0, 65, 130, 230 and 300 degrees (degree 1) is
/// at 0 degrees at t = 0 and at 180 degrees at t = 0.625 (midway between
/// 130 and 230): seen from the first answer, the two points of the second
/// pull equally both ways, so the warm start is itself a critical point of
/// the second average (the long-way midpoint, a saddle on `S^2`). The
/// engine must not return it.
#[test]
fn warm_start_from_the_far_side_is_not_kept() {
    for dim in [3, 4] {
        let pts: Vec<Vec<f64>> = [0.0f64, 65.0, 130.0, 230.0, 300.0]
            .iter()
            .map(|a| {
                let mut p = vec![0.0; dim];
                p[0] = a.to_radians().cos();
                p[1] = a.to_radians().sin();
                p
            })
            .collect();
        let mut batch = CurveBatch::new();
        batch.push_curve(&pts, 1, None, 0).unwrap();
        for t in [0.0, 0.625, 0.0, 0.625, 0.625] {
            batch.push_sample(0, t).unwrap();
        }
        let out = evaluate_curves(&batch, &Iteration::default());
        for i in 0..batch.len() {
            let t = batch.sample(i).1;
            let want = if t == 0.0 { [1.0, 0.0] } else { [-1.0, 0.0] };
            let e = angle(&out.points[i][..2], &want);
            assert_eq!(out.status[i], Status::Converged);
            assert!(
                e <= 1e-15,
                "S^{} sample {i} t = {t}: {:?} is {e} rad from {want:?}",
                dim - 1,
                out.points[i]
            );
        }
        // The same with an explicit warm start at the far side.
        let mut near = [0.0; 4];
        near[0] = 1.0;
        let (p, s, _) = evaluate_sample(&batch, 1, Some(&near), &Iteration::default());
        assert_eq!(s, Status::Converged);
        assert!(
            angle(&p[..2], &[-1.0, 0.0]) <= 1e-15,
            "S^{}: {p:?}",
            dim - 1
        );
    }
}
