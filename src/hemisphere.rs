//! Deciding whether points lie in an open hemisphere.
//!
//! The spherical average of points `p_i` (those of non-zero weight) is well
//! defined when some unit `n` has `n . p_i > 0` for every `i` (Buss &
//! Fillmore's "proper" averages). That holds exactly when the origin is not in
//! the convex hull of the `p_i`, and then the point `x*` of the hull nearest the
//! origin is a witness: `x* . p_i >= |x*|^2 > 0` for every `i`, so the open
//! hemisphere centred on `x* / |x*|` holds them all, each at least
//! `|x*|` (the *margin*) above its boundary plane.
//!
//! `x*` is found with Wolfe's minimum-norm-point algorithm (P. Wolfe, "Finding
//! the nearest point in a polytope", Math. Programming 11, 1976), which
//! terminates after finitely many steps. A cheap test comes first: if
//! `m = sum w_i p_i` already has `m . p_i > 0` for all `i`, the hemisphere
//! centred on `m` works and Wolfe's algorithm is not needed.
//!
//! Precision: when the margin is small, `x*` is a short vector made of
//! points of length 1, and `f64` rounding (about `1e-16` absolute) turns
//! its direction by about `1e-16 / |x*|`: at a margin of `1e-10` the centre
//! would be `1e-6` rad off and fail its own test. So Wolfe's algorithm runs
//! in `f64` first, and where the centre it finds clears the points by less
//! than [`F64_TRUSTED_MARGIN`], again in double-double arithmetic (about
//! 32 digits, `Dd`). Every returned margin is then that of the returned
//! centre, evaluated in double-double and rounded: a set whose
//! hemisphere margin is `1e-10` is reported with margin `1e-10` (to about
//! `1e-16` absolute). The one threshold left is [`MIN_MARGIN`].

use std::ops::{Add, Div, Mul, Neg, Sub};

use crate::sphere::dot;

/// Margins at or below this are treated as zero: the hull holds the origin
/// up to rounding, and the average would not be numerically meaningful.
pub const MIN_MARGIN: f64 = 1e-12;

/// A centre found by Wolfe's algorithm in `f64` is kept without a
/// double-double pass when it clears every point by more than this. Its
/// direction error is about `1e-16 / margin` rad, so the margin it reports
/// is then within about `1e-8` relative of the best one.
pub const F64_TRUSTED_MARGIN: f64 = 1e-4;

/// Outcome of [`find_hemisphere`].
#[derive(Debug, Clone, PartialEq)]
pub enum Hemisphere {
    /// All points lie in the open hemisphere centred on `centre` (a unit
    /// vector); each has `centre . p_i >= margin`.
    Open {
        /// Unit centre of the hemisphere.
        centre: Vec<f64>,
        /// A lower bound on `min_i centre . p_i`.
        margin: f64,
    },
    /// The origin lies in the convex hull (distance `margin <= MIN_MARGIN`).
    None {
        /// Distance from the origin to the hull of the points.
        margin: f64,
    },
}

/// Decides whether the unit vectors `points` (flat, `dim` coordinates each)
/// lie in an open hemisphere. `include(i)` says which points take part (the
/// ones of non-zero weight); `hint` is a first candidate centre (for example
/// the weighted Euclidean mean), tried before the exact algorithm.
pub fn find_hemisphere(
    points: &[f64],
    dim: usize,
    include: impl Fn(usize) -> bool,
    hint: Option<&[f64]>,
) -> Hemisphere {
    let pts: Vec<&[f64]> = points
        .chunks_exact(dim)
        .enumerate()
        .filter(|(i, _)| include(*i))
        .map(|(_, p)| p)
        .collect();
    if let Some(h) = hint {
        let len = dot(h, h).sqrt();
        if len > 0.0 {
            // `MIN_MARGIN` is far above the rounding of these dot products
            // (a few `1e-16`), so a pass here is conclusive.
            let margin = pts.iter().map(|p| dot(p, h)).fold(f64::INFINITY, f64::min) / len;
            if margin > MIN_MARGIN {
                return Hemisphere::Open {
                    centre: h.iter().map(|x| x / len).collect(),
                    margin,
                };
            }
        }
    }
    let x = min_norm_point(&pts, dim);
    let len = dot(&x, &x).sqrt();
    if len > MIN_MARGIN {
        let centre: Vec<f64> = x.iter().map(|v| v / len).collect();
        let margin = exact_margin(&pts, &centre);
        if margin > F64_TRUSTED_MARGIN {
            return Hemisphere::Open { centre, margin };
        }
    }
    // Small (or no) margin: the f64 centre is not accurate enough to tell.
    let x = min_norm_point_in::<Dd>(&pts, dim);
    let len = x.iter().fold(Dd::ZERO, |s, &v| s + v * v).sqrt();
    if len.hi <= MIN_MARGIN {
        return Hemisphere::None {
            margin: len.hi.max(0.0),
        };
    }
    let centre: Vec<f64> = x.iter().map(|&v| (v / len).hi).collect();
    let margin = exact_margin(&pts, &centre);
    if margin > MIN_MARGIN {
        Hemisphere::Open { centre, margin }
    } else {
        Hemisphere::None {
            margin: margin.max(0.0),
        }
    }
}

/// `min_i p_i . c`, each dot product in double-double and rounded once.
fn exact_margin(pts: &[&[f64]], c: &[f64]) -> f64 {
    pts.iter()
        .map(|p| Dd::dot(p, c).hi)
        .fold(f64::INFINITY, f64::min)
}

/// The point of the convex hull of `pts` nearest the origin (Wolfe 1976),
/// in `f64`.
pub fn min_norm_point(pts: &[&[f64]], dim: usize) -> Vec<f64> {
    min_norm_point_in::<f64>(pts, dim)
}

/// The arithmetic Wolfe's algorithm runs in, with its tolerances.
trait Real:
    Copy
    + PartialOrd
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
{
    const ZERO: Self;
    const ONE: Self;
    /// Optimality test, relative to the squared length of the points (1).
    const Z1: f64;
    /// Affine weights at or below this count as non-positive.
    const Z2: f64;
    /// Pivots below this make the corral's affine system singular.
    const PIVOT: f64;
    fn of(x: f64) -> Self;
    fn abs(self) -> Self;
    /// `a . b` for `f64` vectors, at this precision.
    fn dot(a: &[f64], b: &[f64]) -> Self;
}

impl Real for f64 {
    const ZERO: Self = 0.0;
    const ONE: Self = 1.0;
    // Relative tolerances of the kind Wolfe recommends; all points have
    // length about 1 here, so they are absolute too.
    const Z1: f64 = 1e-14;
    const Z2: f64 = 1e-12;
    const PIVOT: f64 = 1e-14;
    fn of(x: f64) -> Self {
        x
    }
    fn abs(self) -> Self {
        f64::abs(self)
    }
    fn dot(a: &[f64], b: &[f64]) -> Self {
        dot(a, b)
    }
}

impl Real for Dd {
    const ZERO: Self = Dd::ZERO;
    const ONE: Self = Dd { hi: 1.0, lo: 0.0 };
    // The same tolerances scaled to about 32 digits.
    const Z1: f64 = 1e-28;
    const Z2: f64 = 1e-24;
    const PIVOT: f64 = 1e-28;
    fn of(x: f64) -> Self {
        Dd { hi: x, lo: 0.0 }
    }
    fn abs(self) -> Self {
        if self.hi < 0.0 {
            -self
        } else {
            self
        }
    }
    fn dot(a: &[f64], b: &[f64]) -> Self {
        Dd::dot(a, b)
    }
}

fn min_norm_point_in<T: Real>(pts: &[&[f64]], dim: usize) -> Vec<T> {
    if pts.is_empty() {
        return vec![T::ZERO; dim];
    }
    let combine = |set: &[usize], lam: &[T]| -> Vec<T> {
        let mut x = vec![T::ZERO; dim];
        for (&j, &l) in set.iter().zip(lam) {
            for (xk, &pk) in x.iter_mut().zip(pts[j]) {
                *xk = *xk + l * T::of(pk);
            }
        }
        x
    };
    let dot_x = |x: &[T], p: &[f64]| {
        x.iter()
            .zip(p)
            .fold(T::ZERO, |s, (&a, &b)| s + a * T::of(b))
    };
    let (z1, z2) = (T::of(T::Z1), T::of(T::Z2));
    let stop = T::of(MIN_MARGIN * MIN_MARGIN);
    let mut set = vec![0usize];
    let mut lam = vec![T::ONE];
    let mut x: Vec<T> = pts[0].iter().map(|&v| T::of(v)).collect();
    let max_major = 50 * (pts.len() + dim);
    for _ in 0..max_major {
        let xx = x.iter().fold(T::ZERO, |s, &v| s + v * v);
        let (j, xj) =
            pts.iter()
                .enumerate()
                .map(|(j, p)| (j, dot_x(&x, p)))
                .fold((0, None::<T>), |a, b| match a.1 {
                    Some(v) if !(b.1 < v) => a,
                    _ => (b.0, Some(b.1)),
                });
        let xj = xj.unwrap_or(xx);
        if xj >= xx - z1 || set.contains(&j) || xx <= stop {
            return x;
        }
        set.push(j);
        lam.push(T::ZERO);
        // Minor cycle: move towards the affine minimiser of the corral,
        // dropping points whose weight would turn negative.
        loop {
            let Some(alpha) = affine_min_norm::<T>(pts, &set) else {
                return x;
            };
            if alpha.iter().all(|&a| a > z2) {
                lam = alpha;
                x = combine(&set, &lam);
                break;
            }
            let theta = lam
                .iter()
                .zip(&alpha)
                .filter(|&(_, &a)| !(a > z2))
                .map(|(&l, &a)| l / (l - a))
                .fold(T::ONE, |m, v| if v < m { v } else { m });
            for (l, &a) in lam.iter_mut().zip(&alpha) {
                *l = *l + theta * (a - *l);
            }
            let keep: Vec<bool> = lam.iter().map(|&l| l > z2).collect();
            let mut k = 0;
            set.retain(|_| {
                k += 1;
                keep[k - 1]
            });
            let mut k = 0;
            lam.retain(|_| {
                k += 1;
                keep[k - 1]
            });
            let total = lam.iter().fold(T::ZERO, |s, &l| s + l);
            lam.iter_mut().for_each(|l| *l = *l / total);
            x = combine(&set, &lam);
            if set.len() <= 1 {
                break;
            }
        }
    }
    x
}

/// Weights `alpha` (summing to 1) of the point of least norm in the affine
/// hull of `pts[set]`: solves `[G 1; 1^T 0] [alpha; mu] = [0; 1]` with `G` the
/// Gram matrix, by Gaussian elimination with partial pivoting. `None` when the
/// system is singular (affinely dependent corral).
fn affine_min_norm<T: Real>(pts: &[&[f64]], set: &[usize]) -> Option<Vec<T>> {
    let m = set.len() + 1;
    let mut a = vec![T::ZERO; m * (m + 1)];
    let at = |r: usize, c: usize| r * (m + 1) + c;
    for (r, &i) in set.iter().enumerate() {
        for (c, &j) in set.iter().enumerate() {
            a[at(r, c)] = T::dot(pts[i], pts[j]);
        }
        a[at(r, m - 1)] = T::ONE;
        a[at(m - 1, r)] = T::ONE;
    }
    a[at(m - 1, m)] = T::ONE;
    for col in 0..m {
        let mut piv = col;
        for r in col + 1..m {
            if a[at(r, col)].abs() > a[at(piv, col)].abs() {
                piv = r;
            }
        }
        if !(a[at(piv, col)].abs() >= T::of(T::PIVOT)) {
            return None;
        }
        for c in 0..=m {
            a.swap(at(col, c), at(piv, c));
        }
        for r in 0..m {
            if r != col {
                let f = a[at(r, col)] / a[at(col, col)];
                for c in col..=m {
                    a[at(r, c)] = a[at(r, c)] - f * a[at(col, c)];
                }
            }
        }
    }
    Some((0..m - 1).map(|r| a[at(r, m)] / a[at(r, r)]).collect())
}

/// A double-double number `hi + lo` (`|lo| <= ulp(hi) / 2`): about 106
/// bits of significand from pairs of `f64` (Dekker 1971; Hida, Li and
/// Bailey, "Library for double-double and quad-double arithmetic", 2007).
/// The operations are the accurate ("IEEE") variants, correct to a few
/// units of `2^-104` relative.
#[derive(Debug, Clone, Copy, PartialEq, PartialOrd)]
pub(crate) struct Dd {
    /// The leading part (the value rounded to `f64`).
    pub hi: f64,
    /// The rest.
    pub lo: f64,
}

#[inline]
fn two_sum(a: f64, b: f64) -> (f64, f64) {
    let s = a + b;
    let bb = s - a;
    (s, (a - (s - bb)) + (b - bb))
}

#[inline]
fn quick_two_sum(a: f64, b: f64) -> (f64, f64) {
    let s = a + b;
    (s, b - (s - a))
}

#[inline]
fn two_prod(a: f64, b: f64) -> (f64, f64) {
    let p = a * b;
    (p, a.mul_add(b, -p))
}

impl Dd {
    /// Zero.
    pub const ZERO: Dd = Dd { hi: 0.0, lo: 0.0 };

    fn from_pair((hi, lo): (f64, f64)) -> Dd {
        let (hi, lo) = quick_two_sum(hi, lo);
        Dd { hi, lo }
    }

    /// `a . b` for `f64` vectors: exact products, compensated sum.
    pub(crate) fn dot(a: &[f64], b: &[f64]) -> Dd {
        a.iter()
            .zip(b)
            .fold(Dd::ZERO, |s, (&x, &y)| s + Dd::from_pair(two_prod(x, y)))
    }

    /// The square root (of a non-negative number), by one Newton step
    /// from the `f64` root.
    pub(crate) fn sqrt(self) -> Dd {
        if !(self.hi > 0.0) {
            return Dd::ZERO;
        }
        let s = Dd {
            hi: self.hi.sqrt(),
            lo: 0.0,
        };
        s + (self - s * s)
            / Dd {
                hi: 2.0 * s.hi,
                lo: 0.0,
            }
    }
}

impl Add for Dd {
    type Output = Dd;
    #[inline]
    fn add(self, b: Dd) -> Dd {
        let (s, e) = two_sum(self.hi, b.hi);
        let (t, f) = two_sum(self.lo, b.lo);
        let (s, e) = quick_two_sum(s, e + t);
        Dd::from_pair((s, e + f))
    }
}

impl Neg for Dd {
    type Output = Dd;
    #[inline]
    fn neg(self) -> Dd {
        Dd {
            hi: -self.hi,
            lo: -self.lo,
        }
    }
}

impl Sub for Dd {
    type Output = Dd;
    #[inline]
    fn sub(self, b: Dd) -> Dd {
        self + (-b)
    }
}

impl Mul for Dd {
    type Output = Dd;
    #[inline]
    fn mul(self, b: Dd) -> Dd {
        let (p, e) = two_prod(self.hi, b.hi);
        Dd::from_pair((p, e + (self.hi * b.lo + self.lo * b.hi)))
    }
}

impl Div for Dd {
    type Output = Dd;
    #[inline]
    fn div(self, b: Dd) -> Dd {
        let q1 = self.hi / b.hi;
        let r = self - b * Dd { hi: q1, lo: 0.0 };
        let q2 = r.hi / b.hi;
        let r = r - b * Dd { hi: q2, lo: 0.0 };
        let q3 = r.hi / b.hi;
        Dd::from_pair(quick_two_sum(q1, q2)) + Dd { hi: q3, lo: 0.0 }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn decide(points: &[[f64; 3]]) -> Hemisphere {
        let flat: Vec<f64> = points.iter().flatten().copied().collect();
        find_hemisphere(&flat, 3, |_| true, None)
    }

    #[test]
    fn hemisphere_antipodal_pair_is_none() {
        assert!(matches!(
            decide(&[[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]]),
            Hemisphere::None { .. }
        ));
    }

    #[test]
    fn hemisphere_octahedron_vertices_surround_origin() {
        let pts = [
            [1.0, 0.0, 0.0],
            [-1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, -1.0, 0.0],
            [0.0, 0.0, 1.0],
            [0.0, 0.0, -1.0],
        ];
        assert!(matches!(decide(&pts), Hemisphere::None { .. }));
    }

    #[test]
    fn hemisphere_tetrahedron_surrounds_origin() {
        let s = 1.0 / 3f64.sqrt();
        let pts = [[s, s, s], [s, -s, -s], [-s, s, -s], [-s, -s, s]];
        assert!(matches!(decide(&pts), Hemisphere::None { .. }));
    }

    #[test]
    fn hemisphere_found_when_mean_test_fails() {
        // Many points near +x and one near -x off to the side: the mean
        // direction fails the quick test, but a tilted hemisphere works.
        let e = 0.05f64;
        let pts = [
            [1.0, 0.0, 0.0],
            [e.cos(), e.sin(), 0.0],
            [(2.0 * e).cos(), (2.0 * e).sin(), 0.0],
            [-(0.3f64.cos()), 0.3f64.sin() + 0.6, 0.0],
        ];
        let pts: Vec<[f64; 3]> = pts
            .iter()
            .map(|p| {
                let l = (p[0] * p[0] + p[1] * p[1]).sqrt();
                [p[0] / l, p[1] / l, 0.0]
            })
            .collect();
        match decide(&pts) {
            Hemisphere::Open { centre, margin } => {
                assert!(margin > 0.0);
                for p in &pts {
                    assert!(dot(p, &centre) >= margin * (1.0 - 1e-12));
                }
            }
            h => panic!("expected a hemisphere, got {h:?}"),
        }
    }

    #[test]
    fn min_norm_point_of_segment_is_foot_of_perpendicular() {
        let a = [1.0, 1.0];
        let b = [1.0, -3.0];
        let x = min_norm_point(&[&a, &b], 2);
        assert!((x[0] - 1.0).abs() < 1e-14 && x[1].abs() < 1e-14, "{x:?}");
    }
    /// `n` points on the circle of latitude `lat` of `S^2` at longitudes `lons`.
    fn on_latitude(lat: f64, lons: &[f64]) -> Vec<[f64; 3]> {
        lons.iter()
            .map(|&l| [lat.cos() * l.cos(), lat.cos() * l.sin(), lat.sin()])
            .collect()
    }

    #[test]
    fn hemisphere_margin_of_points_just_above_a_great_circle_is_found_exactly() {
        // Three points at latitude h whose longitudes span more than a half
        // circle: their hull lies in the plane z = sin(h) and holds the
        // point (0, 0, sin h), so the best hemisphere is the northern one
        // with margin exactly sin(h) (the exact points, as rounded to f64,
        // have z within an ulp of sin h).
        for h in [1e-6, 1e-8, 1e-10, -1e-10, 1e-11] {
            for lons in [[0.0, 2.1, 4.2], [0.3, 2.0, 3.9], [1.0, 3.0, 5.5]] {
                let pts = on_latitude(h, &lons);
                let z = pts[0][2].abs();
                match decide(&pts) {
                    Hemisphere::Open { centre, margin } => {
                        assert!(
                            (margin - z).abs() <= 1e-18,
                            "h {h:e}, lons {lons:?}: margin {margin:e}, want {z:e}"
                        );
                        assert!((centre[2] - h.signum()).abs() <= 1e-15, "centre {centre:?}");
                    }
                    other => panic!("h {h:e}, lons {lons:?}: {other:?}"),
                }
            }
        }
    }

    #[test]
    fn hemisphere_of_nearly_antipodal_pairs_is_found_with_its_margin() {
        // p and q at angle pi - g: the nearest point of the segment is the
        // midpoint, at distance sin(g / 2) from the origin.
        for g in [1e-4, 1e-6, 1e-8, 1e-10] {
            for dim in [3, 4] {
                let a = 0.7f64;
                let mut p = vec![0.0; dim];
                let mut q = vec![0.0; dim];
                (p[0], p[1]) = (a.cos(), a.sin());
                let b = a + std::f64::consts::PI - g;
                (q[0], q[1]) = (b.cos(), b.sin());
                let flat: Vec<f64> = p.iter().chain(&q).copied().collect();
                let want = (g / 2.0).sin();
                match find_hemisphere(&flat, dim, |_| true, None) {
                    Hemisphere::Open { centre, margin } => {
                        // The rounding of p and q (1e-16 each) moves the
                        // best margin by about that much.
                        assert!(
                            (margin - want).abs() <= 1e-15,
                            "gap {g:e}, dim {dim}: margin {margin:e}, want {want:e}"
                        );
                        for r in [&p, &q] {
                            assert!(dot(r, &centre) >= margin - 4.0 * f64::EPSILON);
                        }
                    }
                    other => panic!("gap {g:e}, dim {dim}: {other:?}"),
                }
            }
        }
    }

    #[test]
    fn double_double_finds_the_margin_f64_misses() {
        // Why the double-double pass exists: in f64 the centre of the set
        // above is turned by rounding far more than its margin.
        let pts = on_latitude(1e-10, &[0.3, 2.0, 3.9]);
        let refs: Vec<&[f64]> = pts.iter().map(|p| &p[..]).collect();
        let x = min_norm_point(&refs, 3);
        let len = dot(&x, &x).sqrt();
        let centre: Vec<f64> = x.iter().map(|v| v / len).collect();
        let off = (exact_margin(&refs, &centre) - 1e-10).abs();
        let x = min_norm_point_in::<Dd>(&refs, 3);
        let len = x.iter().fold(Dd::ZERO, |s, &v| s + v * v).sqrt();
        let centre: Vec<f64> = x.iter().map(|&v| (v / len).hi).collect();
        let off_dd = (exact_margin(&refs, &centre) - 1e-10).abs();
        println!("f64 margin off by {off:e}, double-double by {off_dd:e}");
        assert!(off_dd < 1e-20, "double-double: margin off by {off_dd:e}");
        assert!(off > 1e-13, "f64: margin off by only {off:e}");
    }

    #[test]
    fn dd_arithmetic_keeps_about_32_digits() {
        // (1 + 2^-60)^2 - 1 = 2^-59 + 2^-120: invisible in f64.
        let e = 2f64.powi(-60);
        let x = Dd { hi: 1.0, lo: e };
        let y = x * x - Dd { hi: 1.0, lo: 0.0 };
        assert_eq!(y.hi, 2.0 * e);
        let third = Dd { hi: 1.0, lo: 0.0 } / Dd { hi: 3.0, lo: 0.0 };
        let back = third * Dd { hi: 3.0, lo: 0.0 } - Dd { hi: 1.0, lo: 0.0 };
        assert!(back.hi.abs() < 1e-31, "{back:?}");
        let r = Dd { hi: 2.0, lo: 0.0 }.sqrt();
        let sq = r * r - Dd { hi: 2.0, lo: 0.0 };
        assert!(sq.hi.abs() < 1e-31, "{sq:?}");
    }
}
