//! B-spline basis functions on a knot vector (de Boor; Piegl & Tiller, *The
//! NURBS Book*, ch. 2).
//!
//! For control points `p_0..p_n` and degree `k`, a knot vector is
//! `u_0 <= u_1 <= ... <= u_(n+k+1)` (`n + k + 2` knots). On the domain
//! `[u_k, u_(n+1)]` the basis functions `N_0..N_n` are non-negative and sum to
//! 1, and at `t` in the span `[u_s, u_(s+1))` only `N_(s-k)..N_s` are non-zero.
//! No knot may appear more than `k + 1` times.

use crate::error::{Error, Result};

/// A validated knot vector for a given degree and number of control points.
///
/// ```
/// use sphspline::KnotVector;
/// // The Bezier knots of a cubic: the basis is the Bernstein polynomials.
/// let kv = KnotVector::bezier(4)?;
/// assert_eq!((kv.knots(), kv.domain()), (&[0.0, 0.0, 0.0, 0.0, 1.0, 1.0, 1.0, 1.0][..], (0.0, 1.0)));
/// let (t, mut n) = (0.3, [0.0; 4]);
/// kv.basis(kv.span(t)?, t, &mut n);
/// let s = 1.0 - t;
/// let bernstein = [s * s * s, 3.0 * t * s * s, 3.0 * t * t * s, t * t * t];
/// assert!(n.iter().zip(bernstein).all(|(a, b)| (a - b).abs() < 1e-15));
/// let e = KnotVector::new(vec![0.0, 0.0, 1.0, 0.5], 1, 2).unwrap_err();
/// assert!(e.to_string().contains("knots must be non-decreasing"));
/// # Ok::<(), sphspline::Error>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct KnotVector {
    knots: Vec<f64>,
    degree: usize,
}

impl KnotVector {
    /// Checks `knots` for `control_points` control points of degree `degree`:
    /// finite, non-decreasing, `control_points + degree + 1` of them, no knot
    /// repeated more than `degree + 1` times, and a non-empty domain
    /// `u_k < u_(n+1)`.
    pub fn new(knots: Vec<f64>, degree: usize, control_points: usize) -> Result<Self> {
        check_degree(degree, control_points)?;
        let want = knot_count(control_points, degree)?;
        if knots.len() != want {
            return Err(Error::InvalidKnots(format!(
                "{} knots given; degree {degree} with {control_points} control points needs {want}",
                knots.len()
            )));
        }
        if let Some(i) = knots.iter().position(|u| !u.is_finite()) {
            return Err(Error::InvalidKnots(format!(
                "knot {i}: not a finite number"
            )));
        }
        if let Some(i) = knots.windows(2).position(|w| w[1] < w[0]) {
            return Err(Error::InvalidKnots(format!(
                "knot {} ({}) is less than knot {i} ({}): knots must be non-decreasing",
                i + 1,
                knots[i + 1],
                knots[i]
            )));
        }
        let mut start = 0;
        while start < knots.len() {
            let run = knots[start..]
                .iter()
                .take_while(|&&u| u == knots[start])
                .count();
            if run > degree + 1 {
                return Err(Error::InvalidKnots(format!(
                    "knot value {} at index {start} repeats {run} times; at most degree + 1 = {} allowed",
                    knots[start],
                    degree + 1
                )));
            }
            start += run;
        }
        let (lo, hi) = (knots[degree], knots[control_points]);
        if !(lo < hi) {
            return Err(Error::InvalidKnots(format!(
                "empty domain: u_{degree} = {lo} must be less than u_{control_points} = {hi}"
            )));
        }
        Ok(KnotVector { knots, degree })
    }

    /// Clamped uniform knots on `[0, 1]`: `0` and `1` repeated `degree + 1`
    /// times, interior knots evenly spaced. The curve starts at the first
    /// control point and ends at the last.
    pub fn clamped_uniform(control_points: usize, degree: usize) -> Result<Self> {
        check_degree(degree, control_points)?;
        let interior = control_points - degree - 1;
        let mut knots = vec![0.0; degree + 1];
        knots.extend((1..=interior).map(|j| j as f64 / (interior + 1) as f64));
        knots.extend(std::iter::repeat_n(1.0, degree + 1));
        Ok(KnotVector { knots, degree })
    }

    /// The Bezier knot vector of degree `control_points - 1`: `0` and `1`
    /// each repeated `control_points` times. Its basis functions are the
    /// Bernstein polynomials.
    pub fn bezier(control_points: usize) -> Result<Self> {
        if control_points == 0 {
            return Err(Error::Empty);
        }
        Self::clamped_uniform(control_points, control_points - 1)
    }

    /// Periodic (unclamped) knots for a closed curve of degree `degree`
    /// through `breaks.len() - 1` distinct control points: `breaks` are the
    /// knots of one period `tau_0 <= ... <= tau_n` (`T = tau_n - tau_0 > 0`),
    /// extended by `k` knots on each side with period `T`
    /// (`u_(k+i) = tau_i`, `u_(k-j) = tau_(n-j) - T`, `u_(n+k+j) = tau_j + T`).
    ///
    /// The knot vector is that of an ordinary B-spline with `n + k` control
    /// points, the first `k` repeated at the end ([`SphereBSpline::closed`]):
    /// its domain `[tau_0, tau_n]` is one period and the curve is `C^(k-1)`
    /// across the seam at `tau_0 = tau_n` wherever it is at a simple knot.
    ///
    /// [`SphereBSpline::closed`]: crate::SphereBSpline::closed
    pub fn periodic(breaks: &[f64], degree: usize) -> Result<Self> {
        if breaks.len() < 2 {
            return Err(Error::InvalidKnots(format!(
                "a closed curve needs the knots of one period (at least 2), got {}",
                breaks.len()
            )));
        }
        let n = breaks.len() - 1;
        let period = breaks[n] - breaks[0];
        if !(period.is_finite() && period > 0.0) {
            return Err(Error::InvalidKnots(format!(
                "the period's knots must span a positive, finite period, got [{}, {}]",
                breaks[0], breaks[n]
            )));
        }
        if degree > n {
            return Err(Error::InvalidParameter(format!(
                "a closed curve of degree {degree} needs at least {degree} control points, got {n}"
            )));
        }
        let mut knots = Vec::with_capacity(n + 2 * degree + 1);
        knots.extend((0..degree).map(|j| breaks[n - degree + j] - period));
        knots.extend_from_slice(breaks);
        knots.extend((1..=degree).map(|j| breaks[j] + period));
        KnotVector::new(knots, degree, n + degree)
    }

    /// Uniform periodic knots on `[0, 1]` for `control_points` distinct
    /// control points (see [`KnotVector::periodic`]).
    pub fn periodic_uniform(control_points: usize, degree: usize) -> Result<Self> {
        if control_points == 0 {
            return Err(Error::Empty);
        }
        let n = control_points;
        let breaks: Vec<f64> = (0..=n).map(|i| i as f64 / n as f64).collect();
        Self::periodic(&breaks, degree)
    }

    /// The knots `u_0..u_(n+k+1)`.
    pub fn knots(&self) -> &[f64] {
        &self.knots
    }

    /// The degree `k`.
    pub fn degree(&self) -> usize {
        self.degree
    }

    /// The number of control points `n + 1`.
    pub fn control_points(&self) -> usize {
        self.knots.len() - self.degree - 1
    }

    /// The parameter domain `[u_k, u_(n+1)]`.
    pub fn domain(&self) -> (f64, f64) {
        (self.knots[self.degree], self.knots[self.control_points()])
    }

    /// The knot span `s` (with `k <= s <= n` and `u_s < u_(s+1)`) holding `t`:
    /// `u_s <= t < u_(s+1)`, or the last non-empty span when `t` is the end of
    /// the domain.
    ///
    /// A `t` within `4 eps` times the larger end's magnitude outside the
    /// domain counts as that end (`END_SLACK`, `clamp_to_domain`); further
    /// outside is [`Error::OutOfDomain`].
    pub fn span(&self, t: f64) -> Result<usize> {
        let (lo, hi) = self.domain();
        let t = clamp_to_domain(t, lo, hi)?;
        Ok(find_span(
            &self.knots,
            self.degree,
            self.control_points(),
            t,
        ))
    }

    /// The span whose polynomial pieces hold `t` when they are continued
    /// past the ends (extrapolation): [`KnotVector::span`] in the domain
    /// (and within its rounding slack), the first non-empty span below it,
    /// the last above it. Its `k + 1` basis polynomials still sum to 1 at
    /// any `t`, but some are negative outside the domain.
    ///
    /// # Errors
    /// [`Error::OutOfDomain`] for a `t` that is not finite.
    pub fn span_extended(&self, t: f64) -> Result<usize> {
        let (lo, hi) = self.domain();
        if !t.is_finite() || clamp_to_domain(t, lo, hi).is_ok() {
            return self.span(t);
        }
        let mut spans = self.spans();
        let end = if t < lo { spans.next() } else { spans.last() };
        // A validated knot vector has a non-empty domain, so a span.
        end.ok_or(Error::OutOfDomain { t, lo, hi })
    }

    /// The `k + 1` non-zero basis values `N_(s-k)(t)..N_s(t)` at `t` in span
    /// `s`, written into `out` (length `k + 1`).
    pub fn basis(&self, span: usize, t: f64, out: &mut [f64]) {
        basis_funs(&self.knots, self.degree, span, t, out);
    }

    /// Basis values and derivatives up to `order` at `t` in span `s`:
    /// `ders[r][j]` is the `r`-th derivative of `N_(s-k+j)` at `t`
    /// (Piegl & Tiller, eqs. 2.9 and 2.10, from the basis functions of
    /// degrees `k - min(order, k)..=k`). Derivatives above the degree are
    /// zero. Memory: the `(order + 1) (k + 1)` values returned plus as many
    /// again at most (no `(k + 1)^2` table); time `O(k^2)` for the orders
    /// up to 2 that curves use.
    ///
    /// # Panics
    /// If `order` is `usize::MAX` (`order + 1` rows cannot exist), or `span`
    /// is not a span of [`KnotVector::spans`].
    pub fn basis_derivatives(&self, span: usize, t: f64, order: usize) -> Vec<Vec<f64>> {
        ders_basis_funs(&self.knots, self.degree, span, t, order)
    }

    /// The non-empty spans `s` (`u_s < u_(s+1)`, `k <= s <= n`).
    pub fn spans(&self) -> impl Iterator<Item = usize> + '_ {
        (self.degree..self.control_points()).filter(|&s| self.knots[s] < self.knots[s + 1])
    }
}

/// Checks that `control_points` (at least 1) suffice for `degree`: at
/// least `degree + 1` of them (compared without computing `degree + 1`,
/// which overflows for `usize::MAX`).
fn check_degree(degree: usize, control_points: usize) -> Result<()> {
    if control_points == 0 {
        return Err(Error::Empty);
    }
    if degree >= control_points {
        return Err(Error::InvalidParameter(format!(
            "degree {degree} needs at least {} control points, got {control_points}",
            degree as u128 + 1
        )));
    }
    Ok(())
}

/// The number of knots `n + k + 2` of `control_points = n + 1` control
/// points of degree `k`, or an error when it overflows `usize`.
fn knot_count(control_points: usize, degree: usize) -> Result<usize> {
    control_points
        .checked_add(degree)
        .and_then(|x| x.checked_add(1))
        .ok_or_else(|| {
            Error::InvalidParameter(format!(
                "{control_points} control points of degree {degree} need \
                 {control_points} + {degree} + 1 = {} knots, more than a vector can hold",
                control_points as u128 + degree as u128 + 1
            ))
        })
}

/// Parameters this many units of rounding (relative to the larger end of
/// the domain) outside `[lo, hi]` are taken as the end: a time computed as
/// `t0 + i * dt`, or read back from text, can land there.
pub const END_SLACK: f64 = 4.0 * f64::EPSILON;

/// `t` clamped to `[lo, hi]` when it lies within [`END_SLACK`] (times the
/// larger of `|lo|`, `|hi|`) outside; [`Error::OutOfDomain`] when further
/// (or NaN).
pub fn clamp_to_domain(t: f64, lo: f64, hi: f64) -> Result<f64> {
    let slack = END_SLACK * lo.abs().max(hi.abs());
    if t >= lo && t <= hi {
        Ok(t)
    } else if t >= lo - slack && t < lo {
        Ok(lo)
    } else if t > hi && t <= hi + slack {
        Ok(hi)
    } else {
        Err(Error::OutOfDomain { t, lo, hi })
    }
}

/// The `j`-th of `count` parameters evenly spaced over the domain
/// `[lo, hi]`, both ends included: `t_j = lo + (hi - lo) j / (count - 1)`,
/// exactly `hi` at the last sample (`lo` when `count <= 1`). The one rule
/// for evenly spaced samples: the batch engines and
/// [`crate::SphereBSpline::even_params`] both sample by it.
#[inline]
pub fn even_param((lo, hi): (f64, f64), j: usize, count: u32) -> f64 {
    if count <= 1 {
        return lo;
    }
    let last = count as usize - 1;
    if j == last {
        hi
    } else {
        lo + (hi - lo) * (j as f64 / last as f64)
    }
}

/// Span search on raw knots (`count` = `n + 1` control points), `t` already
/// known to be in the domain. See [`KnotVector::span`].
#[inline]
pub(crate) fn find_span(knots: &[f64], degree: usize, count: usize, t: f64) -> usize {
    let n = count - 1;
    if t >= knots[n + 1] {
        let mut s = n;
        while s > degree && knots[s] >= knots[s + 1] {
            s -= 1;
        }
        return s;
    }
    // Largest s with u_s <= t; u_k <= t < u_(n+1) puts it in [k, n]. A t
    // rounding below u_k (see `clamp_to_domain`) takes the first span.
    let s = knots[..=n + 1]
        .partition_point(|&u| u <= t)
        .saturating_sub(1);
    s.clamp(degree, n)
}

/// Cox-de Boor basis values (Piegl & Tiller algorithm A2.2) without scratch
/// arrays: `left_j + right_(r+1) = u_(s+r+1) - u_(s+r+1-j)` is read straight
/// from the knots.
#[inline]
pub(crate) fn basis_funs(knots: &[f64], degree: usize, span: usize, t: f64, out: &mut [f64]) {
    out[0] = 1.0;
    for j in 1..=degree {
        let mut saved = 0.0;
        for r in 0..j {
            let right = knots[span + r + 1] - t;
            let left = t - knots[span + r + 1 - j];
            let temp = out[r] / (right + left);
            out[r] = saved + right * temp;
            saved = left * temp;
        }
        out[j] = saved;
    }
}

/// Basis values and their derivatives up to `order` (Piegl & Tiller, eqs.
/// 2.9 and 2.10) in `O(k)` memory per derivative order:
///
/// ```text
/// N_(i,k)^(r)(t) = k! / (k - r)! * sum_(j=0..r) a_(r,j) N_(i+j,k-r)(t),
/// a_(0,0) = 1,
/// a_(r,j) = (a_(r-1,j) - a_(r-1,j-1)) / (u_(i+j+k-r+1) - u_(i+j)),
/// ```
///
/// with `a_(r-1,-1) = a_(r-1,r) = 0`. The basis functions of degrees
/// `k - top..=k` (`top = min(order, k)`) are the last stages of one
/// Cox-de Boor pass (A2.2): `top + 1` rows of at most `k + 1` values, where
/// algorithm A2.3 keeps the whole `(k + 1)^2` triangle (34 GB at degree
/// 65,536). A term whose function `N_(i+j,k-r)` vanishes on span `s` is
/// skipped, as in A2.3; the knot differences of the others contain
/// `[u_s, u_(s+1)]`, so no division is by zero. Time `O(k^2 + k top^2)`.
fn ders_basis_funs(knots: &[f64], p: usize, span: usize, t: f64, order: usize) -> Vec<Vec<f64>> {
    let rows = order
        .checked_add(1)
        .expect("derivative order below usize::MAX");
    let top = order.min(p);
    // stages[top - r][m] = N_(s-q+m, q)(t), q = p - r, m = 0..=q.
    let mut stages: Vec<Vec<f64>> = Vec::with_capacity(top + 1);
    let mut n = vec![0.0; p + 1];
    n[0] = 1.0;
    if p == top {
        stages.push(vec![1.0]);
    }
    for j in 1..=p {
        let mut saved = 0.0;
        for r in 0..j {
            let right = knots[span + r + 1] - t;
            let left = t - knots[span + r + 1 - j];
            let temp = n[r] / (right + left);
            n[r] = saved + right * temp;
            saved = left * temp;
        }
        n[j] = saved;
        if j + top >= p {
            stages.push(n[..=j].to_vec());
        }
    }
    drop(n);
    let mut ders = vec![vec![0.0; p + 1]; rows];
    ders[0].copy_from_slice(&stages[top]);
    let mut prev = vec![0.0; top + 1];
    let mut next = vec![0.0; top + 1];
    // r picks a column across the rows of `ders` (and enters the index
    // arithmetic), so a range is the plain way to say it.
    #[allow(clippy::needless_range_loop)]
    for r in 0..=p {
        prev[0] = 1.0;
        let mut factor = 1.0;
        for k in 1..=top {
            let q = p - k;
            let lower = &stages[top - k];
            let mut d = 0.0;
            for (j, a) in next.iter_mut().enumerate().take(k + 1) {
                // N_(s-p+r+j, q) is N_(s-q+m, q) with m = r + j - k; it is
                // one of span s's functions for 0 <= m <= q.
                *a = 0.0;
                if r + j < k || r + j - k > q {
                    continue;
                }
                let m = r + j - k;
                let hi = if j < k { prev[j] } else { 0.0 };
                let lo = if j > 0 { prev[j - 1] } else { 0.0 };
                *a = (hi - lo) / (knots[span + m + 1] - knots[span + m - q]);
                d += *a * lower[m];
            }
            factor *= (q + 1) as f64;
            ders[k][r] = factor * d;
            std::mem::swap(&mut prev, &mut next);
        }
    }
    ders
}

/// Algorithm A2.3 with its full `(k + 1)^2` table, kept as the reference
/// for [`ders_basis_funs`].
#[cfg(test)]
fn ders_basis_funs_table(
    knots: &[f64],
    p: usize,
    span: usize,
    t: f64,
    order: usize,
) -> Vec<Vec<f64>> {
    let mut ndu = vec![vec![0.0; p + 1]; p + 1];
    let mut left = vec![0.0; p + 1];
    let mut right = vec![0.0; p + 1];
    ndu[0][0] = 1.0;
    for j in 1..=p {
        left[j] = t - knots[span + 1 - j];
        right[j] = knots[span + j] - t;
        let mut saved = 0.0;
        for r in 0..j {
            ndu[j][r] = right[r + 1] + left[j - r];
            let temp = ndu[r][j - 1] / ndu[j][r];
            ndu[r][j] = saved + right[r + 1] * temp;
            saved = left[j - r] * temp;
        }
        ndu[j][j] = saved;
    }
    let rows = order
        .checked_add(1)
        .expect("derivative order below usize::MAX");
    let mut ders = vec![vec![0.0; p + 1]; rows];
    for j in 0..=p {
        ders[0][j] = ndu[j][p];
    }
    let top = order.min(p);
    let mut a = [vec![0.0; p + 1], vec![0.0; p + 1]];
    for r in 0..=p {
        let (mut s1, mut s2) = (0usize, 1usize);
        a[0][0] = 1.0;
        for k in 1..=top {
            let mut d = 0.0;
            let rk = r as isize - k as isize;
            let pk = p - k;
            if r >= k {
                a[s2][0] = a[s1][0] / ndu[pk + 1][rk as usize];
                d = a[s2][0] * ndu[rk as usize][pk];
            }
            let j1 = if rk >= -1 { 1 } else { (-rk) as usize };
            let j2 = if (r as isize - 1) <= pk as isize {
                k - 1
            } else {
                p - r
            };
            for j in j1..=j2 {
                let idx = (rk + j as isize) as usize;
                a[s2][j] = (a[s1][j] - a[s1][j - 1]) / ndu[pk + 1][idx];
                d += a[s2][j] * ndu[idx][pk];
            }
            if r <= pk {
                a[s2][k] = -a[s1][k - 1] / ndu[pk + 1][r];
                d += a[s2][k] * ndu[r][pk];
            }
            ders[k][r] = d;
            std::mem::swap(&mut s1, &mut s2);
        }
    }
    let mut factor = p as f64;
    for (k, row) in ders.iter_mut().enumerate().skip(1).take(top) {
        row.iter_mut().for_each(|v| *v *= factor);
        factor *= (p - k) as f64;
    }
    ders
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn even_param_hits_both_ends_exactly() {
        assert_eq!(even_param((0.1, 0.7), 0, 5), 0.1);
        assert_eq!(even_param((0.1, 0.7), 4, 5), 0.7);
        assert_eq!(even_param((0.1, 0.7), 0, 1), 0.1);
    }

    /// Cox-de Boor recursion written out directly, as an independent reference.
    fn cox_de_boor(knots: &[f64], i: usize, k: usize, t: f64, last: bool) -> f64 {
        if k == 0 {
            let inside = knots[i] <= t && t < knots[i + 1];
            let at_end = last && t == knots[i + 1] && knots[i] < knots[i + 1];
            return if inside || at_end { 1.0 } else { 0.0 };
        }
        let mut v = 0.0;
        let d1 = knots[i + k] - knots[i];
        if d1 > 0.0 {
            v += (t - knots[i]) / d1 * cox_de_boor(knots, i, k - 1, t, last);
        }
        let d2 = knots[i + k + 1] - knots[i + 1];
        if d2 > 0.0 {
            v += (knots[i + k + 1] - t) / d2 * cox_de_boor(knots, i + 1, k - 1, t, last);
        }
        v
    }

    #[test]
    fn basis_matches_cox_de_boor_and_sums_to_one() {
        let knots = vec![0.0, 0.0, 0.0, 0.0, 0.2, 0.5, 0.5, 0.9, 1.0, 1.0, 1.0, 1.0];
        let kv = KnotVector::new(knots.clone(), 3, 8).unwrap();
        let mut out = [0.0; 4];
        for i in 0..=100 {
            let t = i as f64 / 100.0;
            let s = kv.span(t).unwrap();
            kv.basis(s, t, &mut out);
            assert!((out.iter().sum::<f64>() - 1.0).abs() < 1e-15);
            // Span s of the last segment ends at u_(n+1); the reference
            // treats t = 1 as inside the last non-empty interval.
            let last = t == 1.0;
            for j in 0..8 {
                let want = cox_de_boor(&knots, j, 3, t, last);
                let got = if j + 3 >= s && j <= s {
                    out[j + 3 - s]
                } else {
                    0.0
                };
                assert!((got - want).abs() < 1e-14, "t={t} j={j}: {got} vs {want}");
            }
        }
    }

    #[test]
    fn basis_derivatives_match_finite_differences() {
        let kv =
            KnotVector::new(vec![0.0, 0.0, 0.0, 0.0, 0.3, 0.6, 1.0, 1.0, 1.0, 1.0], 3, 6).unwrap();
        let t = 0.45;
        let s = kv.span(t).unwrap();
        let d = kv.basis_derivatives(s, t, 3);
        let h = 1e-5;
        let f = |t: f64| {
            let mut o = [0.0; 4];
            kv.basis(s, t, &mut o);
            o
        };
        let (a, b, c) = (f(t - h), f(t), f(t + h));
        for j in 0..4 {
            assert!((d[0][j] - b[j]).abs() < 1e-15);
            assert!((d[1][j] - (c[j] - a[j]) / (2.0 * h)).abs() < 1e-8);
            assert!((d[2][j] - (c[j] - 2.0 * b[j] + a[j]) / (h * h)).abs() < 1e-4);
        }
        let sum: f64 = d[3].iter().sum();
        assert!(
            sum.abs() < 1e-9,
            "third derivatives must sum to zero, got {sum}"
        );
    }

    /// Knots for `degree` and `control_points` from `gaps` (a zero gap
    /// repeats a knot), each run capped at `degree + 1` knots by turning
    /// further zero gaps into `0.5`. `None` if the domain is empty.
    fn knots_from_gaps(gaps: &[f64], degree: usize, control_points: usize) -> Option<KnotVector> {
        let mut knots = vec![0.0];
        let mut run = 1;
        for &g in gaps.iter().take(control_points + degree) {
            let g = if g == 0.0 && run == degree + 1 {
                0.5
            } else {
                g
            };
            run = if g == 0.0 { run + 1 } else { 1 };
            knots.push(knots.last().unwrap() + g);
        }
        KnotVector::new(knots, degree, control_points).ok()
    }

    /// `|got - want| <= tol * scale` for every entry, where `scale` is the
    /// largest `|want|` of the row (at least 1): rows of derivatives are
    /// sums of terms of that size.
    fn assert_rows_close(got: &[Vec<f64>], want: &[Vec<f64>], tol: f64, what: &str) {
        assert_eq!(got.len(), want.len(), "{what}: rows");
        for (r, (g, w)) in got.iter().zip(want).enumerate() {
            assert_eq!(g.len(), w.len(), "{what}: row {r}");
            let scale = w.iter().fold(1.0f64, |m, x| m.max(x.abs()));
            for (j, (a, b)) in g.iter().zip(w).enumerate() {
                assert!(
                    (a - b).abs() <= tol * scale,
                    "{what}: derivative {r} of N_{j}: {a} vs {b} (scale {scale})"
                );
            }
        }
    }

    use proptest::prelude::*;

    fn gap() -> impl Strategy<Value = f64> {
        prop_oneof![1 => Just(0.0), 3 => 0.01f64..1.0]
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(512))]

        /// The O(k)-memory derivatives agree with the A2.3 table on random
        /// knots (repeated knots included), degrees 0..=8, every span and
        /// orders up to `degree + 1`, at random points and at knots.
        #[test]
        fn basis_derivatives_match_the_table(
            degree in 0usize..=8,
            extra in 0usize..6,
            gaps in prop::collection::vec(gap(), 24),
            f in 0.0f64..=1.0,
        ) {
            let count = degree + 1 + extra;
            let kv = knots_from_gaps(&gaps, degree, count);
            prop_assume!(kv.is_some());
            let kv = kv.unwrap();
            let u = kv.knots();
            for s in kv.spans() {
                for t in [u[s], u[s] + f * (u[s + 1] - u[s]), u[s + 1]] {
                    let order = degree + 1;
                    let got = ders_basis_funs(u, degree, s, t, order);
                    let want = ders_basis_funs_table(u, degree, s, t, order);
                    assert_rows_close(&got, &want, 1e-12, &format!("span {s}, t = {t}"));
                    let mut n = vec![0.0; degree + 1];
                    basis_funs(u, degree, s, t, &mut n);
                    prop_assert_eq!(&got[0], &n);
                    prop_assert!(got[order].iter().all(|&x| x == 0.0));
                }
            }
        }

        /// First and second derivatives against central differences of
        /// `basis_funs` on the same span's polynomial piece, with step `h`
        /// a ten-thousandth of the span: truncation `h^2 |N'''| / 6` (and
        /// `h^2 |N''''| / 12`) is below `1e-6` of the row's scale for these
        /// degrees; rounding adds at most `eps / h` (and `4 eps / h^2`),
        /// the values being at most 1.
        #[test]
        fn basis_derivatives_match_finite_differences_of_basis(
            degree in 0usize..=8,
            extra in 0usize..6,
            gaps in prop::collection::vec(gap(), 24),
            f in 0.0f64..=1.0,
        ) {
            let count = degree + 1 + extra;
            let kv = knots_from_gaps(&gaps, degree, count);
            prop_assume!(kv.is_some());
            let kv = kv.unwrap();
            let u = kv.knots();
            let b = |s: usize, t: f64| {
                let mut o = vec![0.0; degree + 1];
                basis_funs(u, degree, s, t, &mut o);
                o
            };
            for s in kv.spans() {
                let w = u[s + 1] - u[s];
                let (t, h) = (u[s] + f * w, 1e-4 * w);
                let d = ders_basis_funs(u, degree, s, t, 2);
                let (a, m, c) = (b(s, t - h), b(s, t), b(s, t + h));
                for (k, round) in [(1, f64::EPSILON / h), (2, 4.0 * f64::EPSILON / (h * h))] {
                    let scale = d[k].iter().fold(1.0f64, |x, v| x.max(v.abs()));
                    for j in 0..=degree {
                        let fd = if k == 1 {
                            (c[j] - a[j]) / (2.0 * h)
                        } else {
                            (c[j] - 2.0 * m[j] + a[j]) / (h * h)
                        };
                        let err = (d[k][j] - fd).abs();
                        prop_assert!(
                            err <= 1e-5 * scale + round,
                            "span {}, t = {}: derivative {} of N_{}: {} vs {} (difference {})",
                            s, t, k, j, d[k][j], fd, err
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn bezier_basis_is_bernstein() {
        let kv = KnotVector::bezier(4).unwrap();
        let t: f64 = 0.3;
        let mut out = [0.0; 4];
        kv.basis(kv.span(t).unwrap(), t, &mut out);
        let u = 1.0 - t;
        let want = [u * u * u, 3.0 * t * u * u, 3.0 * t * t * u, t * t * t];
        for j in 0..4 {
            assert!((out[j] - want[j]).abs() < 1e-16);
        }
    }

    #[test]
    fn knot_vector_rejects_bad_input() {
        let bad = |k: Vec<f64>| KnotVector::new(k, 2, 4).unwrap_err();
        assert!(matches!(bad(vec![0.0; 6]), Error::InvalidKnots(_)));
        assert!(matches!(
            bad(vec![0.0, 0.0, 0.0, 0.5, 0.4, 1.0, 1.0]),
            Error::InvalidKnots(_)
        ));
        assert!(matches!(
            bad(vec![0.0, 0.0, 0.0, f64::NAN, 1.0, 1.0, 1.0]),
            Error::InvalidKnots(_)
        ));
        assert!(matches!(
            bad(vec![0.0, 0.0, 0.0, 0.0, 1.0, 1.0, 1.0]),
            Error::InvalidKnots(_)
        ));
        assert!(matches!(
            bad(vec![0.0, 0.0, 0.0, 1.0, 1.0, 1.0]),
            Error::InvalidKnots(_)
        ));
        assert!(matches!(
            KnotVector::clamped_uniform(2, 3),
            Err(Error::InvalidParameter(_))
        ));
        let kv = KnotVector::clamped_uniform(5, 3).unwrap();
        assert!(matches!(kv.span(1.5), Err(Error::OutOfDomain { .. })));
        assert!(matches!(kv.span(f64::NAN), Err(Error::OutOfDomain { .. })));
    }

    #[test]
    fn span_at_domain_end_skips_empty_spans() {
        let kv = KnotVector::clamped_uniform(6, 3).unwrap();
        assert_eq!(kv.span(1.0).unwrap(), 5);
        assert_eq!(kv.span(0.0).unwrap(), 3);
        assert_eq!(kv.spans().collect::<Vec<_>>(), vec![3, 4, 5]);
    }
}
