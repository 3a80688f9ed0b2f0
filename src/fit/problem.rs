//! The data of a fit and everything about them that stays fixed while the
//! control points move.

use crate::bspline::{basis_funs, find_span, KnotVector};
use crate::error::{Error, Result};

use super::penalty::{penalty_terms, PenaltyTerm};

/// The data of positive weight, the knots and everything about them that
/// stays fixed while the control points move.
pub(super) struct Problem {
    pub(super) dim: usize,
    pub(super) knots: KnotVector,
    /// Active (positive-weight) points, flat; their weights and times.
    pub(super) y: Vec<f64>,
    pub(super) w: Vec<f64>,
    pub(super) t: Vec<f64>,
    /// Knot span of each active point and its `k + 1` basis values (summing to 1).
    pub(super) span: Vec<usize>,
    pub(super) basis: Vec<f64>,
    pub(super) terms: Vec<PenaltyTerm>,
}

impl Problem {
    pub(super) fn new(
        dim: usize,
        y: &[f64],
        t: &[f64],
        w: &[f64],
        active: &[usize],
        knots: KnotVector,
    ) -> Self {
        let k = knots.degree();
        let m = knots.control_points();
        let mut span = Vec::with_capacity(active.len());
        let mut basis = vec![0.0; active.len() * (k + 1)];
        for (a, &i) in active.iter().enumerate() {
            let s = find_span(knots.knots(), k, m, t[i]);
            let b = &mut basis[a * (k + 1)..(a + 1) * (k + 1)];
            basis_funs(knots.knots(), k, s, t[i], b);
            let total: f64 = b.iter().sum();
            b.iter_mut().for_each(|x| *x = x.max(0.0) / total);
            span.push(s);
        }
        Problem {
            dim,
            y: active
                .iter()
                .flat_map(|&i| y[i * dim..(i + 1) * dim].iter().copied())
                .collect(),
            w: active.iter().map(|&i| w[i]).collect(),
            t: active.iter().map(|&i| t[i]).collect(),
            span,
            basis,
            terms: penalty_terms(&knots),
            knots,
        }
    }

    pub(super) fn len(&self) -> usize {
        self.w.len()
    }

    pub(super) fn control_points(&self) -> usize {
        self.knots.control_points()
    }

    /// Half bandwidth (in control points) of the normal matrix.
    pub(super) fn block_bandwidth(&self) -> usize {
        self.knots.degree().max(2)
    }

    /// With `lambda = 0`, the least-squares problem is regular only if the
    /// control points can be matched to data at distinct, increasing times
    /// within their supports (Schoenberg-Whitney). Greedy matching finds such
    /// a matching if there is one (the supports are intervals moving right).
    pub(super) fn check_schoenberg_whitney(&self) -> Result<()> {
        let k = self.knots.degree();
        let m = self.control_points();
        let u = self.knots.knots();
        let mut next = 0;
        let mut last_t = f64::NEG_INFINITY;
        for j in 0..m {
            let mut found = false;
            while next < self.len() {
                let (s, t) = (self.span[next], self.t[next]);
                if s > j + k {
                    break;
                }
                next += 1;
                let v = if s >= j && s - j <= k {
                    self.basis[(next - 1) * (k + 1) + (j + k - s)]
                } else {
                    0.0
                };
                if t > last_t && v > 0.0 {
                    last_t = t;
                    found = true;
                    break;
                }
            }
            if !found {
                return Err(Error::TooFewPoints {
                    needed: m,
                    found: j,
                }
                .at(format!(
                    "control point {j} (support t in ({}, {})): no data point of positive weight \
                     at a time of its own; with smoothing 0 the fit is not determined \
                     (smooth, or use fewer control points)",
                    u[j],
                    u[j + k + 1]
                )));
            }
        }
        Ok(())
    }
}
