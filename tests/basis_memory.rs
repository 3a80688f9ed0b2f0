//! Basis derivatives at a large degree (4,096) in bounded memory, checked
//! against known properties: the values sum to 1, their derivatives to 0,
//! and linear precision `sum_i xi_i N_i(t) = t` on the Greville abscissae
//! `xi_i = (u_(i+1) + ... + u_(i+k)) / k` gives `sum_i xi_i N_i' = 1` and
//! `sum_i xi_i N_i'' = 0`.
//!
//! The peak of the bytes allocated during the call is measured by a
//! counting global allocator (one test in this binary, so no other test
//! allocates meanwhile). The A2.3 table would need `(k + 1)^2` values,
//! 134 MB at this degree.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use sphspline::KnotVector;

struct Counting;

static NOW: AtomicUsize = AtomicUsize::new(0);
static PEAK: AtomicUsize = AtomicUsize::new(0);

// SAFETY: every call is forwarded to the system allocator unchanged; the
// counters only observe the sizes.
#[allow(unsafe_code)]
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        let p = unsafe { System.alloc(l) };
        if !p.is_null() {
            let now = NOW.fetch_add(l.size(), Ordering::SeqCst) + l.size();
            PEAK.fetch_max(now, Ordering::SeqCst);
        }
        p
    }

    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        unsafe { System.dealloc(p, l) };
        NOW.fetch_sub(l.size(), Ordering::SeqCst);
    }
}

#[global_allocator]
static ALLOC: Counting = Counting;

/// `gamma`-style bound on the rounding of a sum of values that each went
/// through at most `steps` roundings: `4 (steps + terms) eps sum |x|`.
fn bound(xs: &[f64], steps: usize) -> f64 {
    4.0 * (steps + xs.len()) as f64 * f64::EPSILON * xs.iter().map(|x| x.abs()).sum::<f64>()
}

#[test]
fn degree_4096_derivatives_sum_right_in_bounded_memory() {
    let k = 4096;
    let kv = KnotVector::clamped_uniform(k + 11, k).unwrap();
    let u = kv.knots();
    let xi: Vec<f64> = (0..kv.control_points())
        .map(|i| u[i + 1..=i + k].iter().sum::<f64>() / k as f64)
        .collect();
    for t in [0.0, 0.03, 1.0 / 3.0, 0.5, 0.97, 1.0] {
        let s = kv.span(t).unwrap();
        let before = NOW.load(Ordering::SeqCst);
        PEAK.store(before, Ordering::SeqCst);
        let d = kv.basis_derivatives(s, t, 2);
        let peak = PEAK.load(Ordering::SeqCst) - before;
        let limit = 16 * (k + 1) * std::mem::size_of::<f64>();
        assert!(
            peak <= limit,
            "t = {t}: {peak} bytes at the peak, more than {limit} (O(k))"
        );
        assert_eq!(d.len(), 3);
        let steps = k + 2;
        let sum0: f64 = d[0].iter().sum();
        assert!(
            (sum0 - 1.0).abs() <= bound(&d[0], steps),
            "t = {t}: values sum to {sum0}"
        );
        for (r, row) in d.iter().enumerate().skip(1) {
            let sum: f64 = row.iter().sum();
            assert!(
                sum.abs() <= bound(row, steps),
                "t = {t}: derivatives {r} sum to {sum}, bound {}",
                bound(row, steps)
            );
            let terms: Vec<f64> = row.iter().zip(&xi[s - k..]).map(|(n, x)| x * n).collect();
            let lin: f64 = terms.iter().sum();
            let want = if r == 1 { 1.0 } else { 0.0 };
            assert!(
                (lin - want).abs() <= bound(&terms, steps),
                "t = {t}: sum xi_i N_i^({r}) = {lin}, want {want}, bound {}",
                bound(&terms, steps)
            );
        }
    }
}
