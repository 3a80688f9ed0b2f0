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

use crate::sphere::dot;

/// Margins at or below this are treated as zero: the hull holds the origin
/// up to rounding, and the average would not be numerically meaningful.
pub const MIN_MARGIN: f64 = 1e-12;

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
    if len <= MIN_MARGIN {
        return Hemisphere::None { margin: len };
    }
    let centre: Vec<f64> = x.iter().map(|v| v / len).collect();
    let margin = pts
        .iter()
        .map(|p| dot(p, &centre))
        .fold(f64::INFINITY, f64::min);
    if margin > MIN_MARGIN {
        Hemisphere::Open { centre, margin }
    } else {
        Hemisphere::None {
            margin: margin.max(0.0),
        }
    }
}

/// The point of the convex hull of `pts` nearest the origin (Wolfe 1976).
pub fn min_norm_point(pts: &[&[f64]], dim: usize) -> Vec<f64> {
    // Relative tolerances of the kind Wolfe recommends; all points have
    // length about 1 here, so they are absolute too.
    const Z1: f64 = 1e-14; // optimality test
    const Z2: f64 = 1e-12; // positivity of affine weights
    if pts.is_empty() {
        return vec![0.0; dim];
    }
    let combine = |set: &[usize], lam: &[f64]| -> Vec<f64> {
        let mut x = vec![0.0; dim];
        for (&j, &l) in set.iter().zip(lam) {
            for (xk, pk) in x.iter_mut().zip(pts[j]) {
                *xk += l * pk;
            }
        }
        x
    };
    let mut set = vec![0usize];
    let mut lam = vec![1.0];
    let mut x = pts[0].to_vec();
    let max_major = 50 * (pts.len() + dim);
    for _ in 0..max_major {
        let xx = dot(&x, &x);
        let (j, xj) = pts
            .iter()
            .enumerate()
            .map(|(j, p)| (j, dot(&x, p)))
            .fold((0, f64::INFINITY), |a, b| if b.1 < a.1 { b } else { a });
        if xj >= xx - Z1 || set.contains(&j) || xx <= MIN_MARGIN * MIN_MARGIN {
            return x;
        }
        set.push(j);
        lam.push(0.0);
        // Minor cycle: move towards the affine minimiser of the corral,
        // dropping points whose weight would turn negative.
        loop {
            let Some(alpha) = affine_min_norm(pts, &set) else {
                return x;
            };
            if alpha.iter().all(|&a| a > Z2) {
                lam = alpha;
                x = combine(&set, &lam);
                break;
            }
            let theta = lam
                .iter()
                .zip(&alpha)
                .filter(|(_, &a)| a <= Z2)
                .map(|(&l, &a)| l / (l - a))
                .fold(1.0f64, f64::min);
            for (l, a) in lam.iter_mut().zip(&alpha) {
                *l += theta * (a - *l);
            }
            let keep: Vec<bool> = lam.iter().map(|&l| l > Z2).collect();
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
            let total: f64 = lam.iter().sum();
            lam.iter_mut().for_each(|l| *l /= total);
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
fn affine_min_norm(pts: &[&[f64]], set: &[usize]) -> Option<Vec<f64>> {
    let m = set.len() + 1;
    let mut a = vec![0.0; m * (m + 1)];
    let at = |r: usize, c: usize| r * (m + 1) + c;
    for (r, &i) in set.iter().enumerate() {
        for (c, &j) in set.iter().enumerate() {
            a[at(r, c)] = dot(pts[i], pts[j]);
        }
        a[at(r, m - 1)] = 1.0;
        a[at(m - 1, r)] = 1.0;
    }
    a[at(m - 1, m)] = 1.0;
    for col in 0..m {
        let piv = (col..m)
            .max_by(|&r, &s| a[at(r, col)].abs().total_cmp(&a[at(s, col)].abs()))
            .unwrap_or(col);
        if a[at(piv, col)].abs() < 1e-14 {
            return None;
        }
        for c in 0..=m {
            a.swap(at(col, c), at(piv, c));
        }
        for r in 0..m {
            if r != col {
                let f = a[at(r, col)] / a[at(col, col)];
                for c in col..=m {
                    a[at(r, c)] -= f * a[at(col, c)];
                }
            }
        }
    }
    Some((0..m - 1).map(|r| a[at(r, m)] / a[at(r, r)]).collect())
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
}
