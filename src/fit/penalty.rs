//! The roughness penalty `R` (see the module docs of [`super`]): second
//! divided differences of the control polygon in tangent coordinates over
//! the Greville abscissae.

use crate::bspline::KnotVector;
use crate::curve::SphereBSpline;
use crate::sphere::{log_map, norm};

/// One term `sqrt(lambda h) D_j` of the penalty: `D_j = alpha l(p_(j+1)) +
/// beta l(p_(j-1))` at `p_j`.
#[derive(Debug, Clone, Copy)]
pub(super) struct PenaltyTerm {
    pub(super) j: usize,
    pub(super) h: f64,
    pub(super) alpha: f64,
    pub(super) beta: f64,
}

/// The Greville abscissae `xi_j = (u_(j+1) + ... + u_(j+k)) / k` (degree `k >= 1`).
pub(super) fn greville(knots: &KnotVector) -> Vec<f64> {
    let k = knots.degree();
    let u = knots.knots();
    (0..knots.control_points())
        .map(|j| u[j + 1..=j + k].iter().sum::<f64>() / k as f64)
        .collect()
}

impl PenaltyTerm {
    /// The weights of `p_(j-1), p_j, p_(j+1)` in `D_j` in the flat limit.
    pub(super) fn coefficients(&self) -> [f64; 3] {
        [self.beta, -(self.alpha + self.beta), self.alpha]
    }
}

pub(super) fn penalty_terms(knots: &KnotVector) -> Vec<PenaltyTerm> {
    let m = knots.control_points();
    let xi = greville(knots);
    (1..m.saturating_sub(1))
        .filter_map(|j| {
            let (gl, gr) = (xi[j] - xi[j - 1], xi[j + 1] - xi[j]);
            (gl > 0.0 && gr > 0.0).then(|| {
                let h = 0.5 * (gl + gr);
                PenaltyTerm {
                    j,
                    h,
                    alpha: 1.0 / (h * gr),
                    beta: 1.0 / (h * gl),
                }
            })
        })
        .collect()
}

/// The roughness `R` of a curve: the penalty of the module docs, in rad^2
/// per unit of `t` cubed. Zero for a geodesic at constant speed. Curves of
/// degree 0 have no roughness (0 is returned).
pub fn roughness(curve: &SphereBSpline) -> f64 {
    if curve.degree() == 0 {
        return 0.0;
    }
    let n = curve.dim();
    let pts: Vec<f64> = curve.control_points().flatten().copied().collect();
    roughness_of(&pts, n, &penalty_terms(curve.knots()))
}

fn roughness_of(ctrl: &[f64], n: usize, terms: &[PenaltyTerm]) -> f64 {
    roughness_with_noise(ctrl, n, terms).0
}

/// The roughness and a bound on its rounding error: each `D_j` is a
/// difference of terms of size `S_j = alpha |l(p_(j+1))| + beta |l(p_(j-1))|`
/// and carries an error up to about `4 eps S_j`, so `|D_j|^2` one of
/// `2 |D_j| 4 eps S_j + (4 eps S_j)^2`. Near a geodesic `R` itself is down
/// at this level, where comparing objectives decides nothing.
pub(super) fn roughness_with_noise(ctrl: &[f64], n: usize, terms: &[PenaltyTerm]) -> (f64, f64) {
    let (mut lp, mut lm) = (vec![0.0; n], vec![0.0; n]);
    let (mut r, mut noise) = (0.0, 0.0);
    for pt in terms {
        let p = &ctrl[pt.j * n..(pt.j + 1) * n];
        log_map(p, &ctrl[(pt.j + 1) * n..(pt.j + 2) * n], &mut lp);
        log_map(p, &ctrl[(pt.j - 1) * n..pt.j * n], &mut lm);
        let s: f64 = lp
            .iter()
            .zip(&lm)
            .map(|(a, b)| {
                let x = pt.alpha * a + pt.beta * b;
                x * x
            })
            .sum();
        let e = 4.0 * f64::EPSILON * (pt.alpha * norm(&lp) + pt.beta * norm(&lm));
        r += pt.h * s;
        noise += pt.h * (2.0 * s.sqrt() * e + e * e);
    }
    (r, noise)
}
