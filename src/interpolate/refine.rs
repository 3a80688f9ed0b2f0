//! Refined interpolation ([`super::Refine`]): where the classic
//! interpolant does not exist, the points plus points of a spherical
//! Catmull-Rom curve between far-apart ones, interpolated classically.

use crate::curve::SphereBSpline;
use crate::error::{Error, Result};
use crate::sphere::{angle, norm, slerp};

use super::classic::{interpolate_open, verify_keys};
use super::options::{InterpolationParams, ANTIPODAL_ANGLE, REFINE_STEP};

/// Rounds of refinement tried, each halving the spacing of the last.
const REFINE_ROUNDS: usize = 3;

/// The refined interpolant through `flat` at `t` (see [`Refine`]): interval
/// `i` is split into `m_i = ceil(theta(c_i, c_(i+1)) / REFINE_STEP)` equal
/// parts of time (at least 2 in every interval when no interval is wider),
/// the points at the new times taken from [`auxiliary_point`]'s curve, and
/// all of them interpolated classically; if that fails, each `m_i` is
/// doubled, up to [`REFINE_ROUNDS`] rounds. Consecutive points
/// (nearly) antipodal have no shortest arc: [`Error::AntipodalPoints`].
pub(super) fn interpolate_refined(
    flat: &[f64],
    dim: usize,
    t: &[f64],
    params: &InterpolationParams,
) -> Result<(SphereBSpline, usize, f64)> {
    let keys: Vec<&[f64]> = flat.chunks_exact(dim).collect();
    let gaps: Vec<f64> = keys.windows(2).map(|w| angle(w[0], w[1])).collect();
    if let Some(i) = gaps
        .iter()
        .position(|&g| g >= std::f64::consts::PI - ANTIPODAL_ANGLE)
    {
        return Err(Error::AntipodalPoints { index: i });
    }
    let mut parts: Vec<usize> = gaps
        .iter()
        .map(|&g| ((g / REFINE_STEP).ceil() as usize).max(1))
        .collect();
    if parts.iter().all(|&m| m == 1) {
        parts.iter_mut().for_each(|m| *m = 2);
    }
    let mut failure = None;
    for _ in 0..REFINE_ROUNDS {
        let mut dense = Vec::new();
        let mut dense_t = Vec::new();
        let mut at_key = Vec::with_capacity(keys.len());
        let mut p = vec![0.0; dim];
        for (i, &m) in parts.iter().enumerate() {
            at_key.push(dense_t.len());
            dense.extend_from_slice(keys[i]);
            dense_t.push(t[i]);
            for j in 1..m {
                let s = t[i] + (t[i + 1] - t[i]) * (j as f64 / m as f64);
                auxiliary_point(&keys, t, i, s, &mut p);
                dense.extend_from_slice(&p);
                dense_t.push(s);
            }
        }
        at_key.push(dense_t.len());
        dense.extend_from_slice(keys[keys.len() - 1]);
        dense_t.push(t[t.len() - 1]);
        let built = interpolate_open(&dense, dim, &dense_t, params).and_then(|(c, it, _)| {
            verify_keys(&c, &dense, &dense_t, params)?;
            // The miss at the caller's points (the others are the curve's
            // own choice).
            let miss = at_key.iter().enumerate().try_fold(0.0f64, |m, (i, &j)| {
                let s = c.eval_with(dense_t[j], None, &params.average)?;
                Ok::<f64, Error>(m.max(angle(&s.point, keys[i])))
            })?;
            Ok((c, it, miss))
        });
        match built {
            Ok(b) => return Ok(b),
            Err(e) => failure = Some(e),
        }
        parts.iter_mut().for_each(|m| *m *= 2);
    }
    Err(failure.unwrap_or_else(|| Error::InvalidParameter("no refinement round ran".into())))
}

/// The point at time `s` of interval `i` (`t_i <= s <= t_(i+1)`) of the
/// auxiliary curve a refined interpolation takes its extra points from: a
/// spherical Catmull-Rom curve (Barry & Goldman's pyramid, with slerp for
/// the linear interpolations and extrapolations and the keys' own times),
/// through `c_(i-1)..c_(i+2)` where they exist (quadratic in the first and
/// last interval, the geodesic when there are two points). It passes
/// through `c_i` at `t_i` and `c_(i+1)` at `t_(i+1)`. Where a level of the
/// pyramid would slerp between near-antipodal points, or the point strays
/// further from the geodesic than the interval is long, the geodesic's
/// point is taken instead.
fn auxiliary_point(keys: &[&[f64]], t: &[f64], i: usize, s: f64, out: &mut [f64]) {
    let dim = out.len();
    // slerp at time s between a (at time ta) and b (at tb), extrapolating.
    let lerp = |a: &[f64], ta: f64, b: &[f64], tb: f64, o: &mut [f64]| -> bool {
        angle(a, b) < 2.5 && slerp(a, b, (s - ta) / (tb - ta), o) && {
            let l = norm(o);
            o.iter_mut().for_each(|x| *x /= l);
            true
        }
    };
    let mut geodesic = vec![0.0; dim];
    if !slerp(
        keys[i],
        keys[i + 1],
        (s - t[i]) / (t[i + 1] - t[i]),
        &mut geodesic,
    ) {
        // Unreachable: the caller refuses antipodal neighbours.
        geodesic.copy_from_slice(keys[i]);
    }
    let (t1, t2) = (t[i], t[i + 1]);
    let (p1, p2) = (keys[i], keys[i + 1]);
    let mut a1 = vec![0.0; dim];
    let mut a3 = vec![0.0; dim];
    let mut b1 = vec![0.0; dim];
    let mut b2 = vec![0.0; dim];
    // The pyramid's levels: a1, geodesic, a3 (the keys' own arcs), then b1
    // and b2 (over two intervals), then their blend over this one.
    let left = i > 0
        && lerp(keys[i - 1], t[i - 1], p1, t1, &mut a1)
        && lerp(&a1, t[i - 1], &geodesic, t2, &mut b1);
    let right = i + 2 < keys.len()
        && lerp(p2, t2, keys[i + 2], t[i + 2], &mut a3)
        && lerp(&geodesic, t1, &a3, t[i + 2], &mut b2);
    let ok = match (left, right) {
        (true, true) => lerp(&b1, t1, &b2, t2, out),
        (true, false) => {
            out.copy_from_slice(&b1);
            true
        }
        (false, true) => {
            out.copy_from_slice(&b2);
            true
        }
        (false, false) => false,
    };
    if !ok || angle(out, &geodesic) > angle(p1, p2) {
        out.copy_from_slice(&geodesic);
    }
}
