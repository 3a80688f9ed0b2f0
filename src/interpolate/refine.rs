//! Refined interpolation ([`super::Refine`]): where the classic
//! interpolant does not exist, the points plus points of a spherical
//! Catmull-Rom curve between far-apart ones, interpolated classically
//! (open or closed).

use crate::curve::SphereBSpline;
use crate::error::{Error, Result};
use crate::sphere::{angle, norm, slerp};

use super::classic::{interpolate_open, verify};
use super::closed::interpolate_closed;
use super::options::{InterpolationParams, ANTIPODAL_ANGLE, REFINE_STEP};

/// Rounds of refinement tried, each halving the spacing of the last.
const REFINE_ROUNDS: usize = 3;

/// A key of the auxiliary curve: the point and its time.
type Key<'a> = (&'a [f64], f64);

/// The refined interpolant through the `n` points `flat` at `t` (see
/// [`Refine`](super::Refine)); open, or with `closed` a loop (`t` then has
/// `n + 1` entries, the last the time the loop is back at the first point,
/// and interval `n - 1` closes it). Interval `i` is split into
/// `m_i = ceil(theta(c_i, c_(i+1)) / REFINE_STEP)` equal parts of time (at
/// least 2 in every interval when no interval is wider), the points at the
/// new times taken from [`auxiliary_point`]'s curve, and all of them
/// interpolated classically (by the closed solver for a loop) and verified
/// as a classic curve is; if that fails, each `m_i` is doubled, up to
/// [`REFINE_ROUNDS`] rounds. Consecutive points (nearly) antipodal have no
/// shortest arc: [`Error::AntipodalPoints`] (for the closing interval, an
/// [`Error::InvalidParameter`] naming the last and first points).
pub(super) fn interpolate_refined(
    flat: &[f64],
    dim: usize,
    t: &[f64],
    closed: bool,
    params: &InterpolationParams,
) -> Result<(SphereBSpline, usize, f64)> {
    let keys: Vec<&[f64]> = flat.chunks_exact(dim).collect();
    let n = keys.len();
    let intervals = if closed { n } else { n - 1 };
    let period = t[t.len() - 1] - t[0];
    // Key j of the sequence continued around the loop (closed), or `None`
    // past the ends (open).
    let key = |j: isize| -> Option<Key<'_>> {
        if closed {
            let (laps, c) = (j.div_euclid(n as isize), j.rem_euclid(n as isize) as usize);
            Some((keys[c], t[c] + laps as f64 * period))
        } else {
            usize::try_from(j)
                .ok()
                .filter(|&c| c < n)
                .map(|c| (keys[c], t[c]))
        }
    };
    let gaps: Vec<f64> = (0..intervals)
        .map(|i| angle(keys[i], keys[(i + 1) % n]))
        .collect();
    if let Some(i) = gaps
        .iter()
        .position(|&g| g >= std::f64::consts::PI - ANTIPODAL_ANGLE)
    {
        if i + 1 == n {
            return Err(Error::InvalidParameter(format!(
                "points {i} (the last) and 0 (the first) are antipodal: no shortest arc closes \
                 the loop; add a point between them (any point of the half great circle the \
                 curve should take)"
            )));
        }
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
        let mut at_key = Vec::with_capacity(n);
        let mut p = vec![0.0; dim];
        for (i, &m) in parts.iter().enumerate() {
            at_key.push(dense_t.len());
            dense.extend_from_slice(keys[i]);
            dense_t.push(t[i]);
            let j = i as isize;
            let (a, b) = ((keys[i], t[i]), (keys[(i + 1) % n], t[i + 1]));
            for part in 1..m {
                let s = a.1 + (b.1 - a.1) * (part as f64 / m as f64);
                auxiliary_point(key(j - 1), a, b, key(j + 2), s, &mut p);
                dense.extend_from_slice(&p);
                dense_t.push(s);
            }
        }
        if closed {
            dense_t.push(t[n]);
        } else {
            at_key.push(dense_t.len());
            dense.extend_from_slice(keys[n - 1]);
            dense_t.push(t[n - 1]);
        }
        let points = dense.len() / dim;
        let solved = if closed {
            interpolate_closed(&dense, dim, &dense_t, params)
        } else {
            interpolate_open(&dense, dim, &dense_t, params)
        };
        let built = solved.and_then(|(c, it, _)| {
            verify(&c, &dense, &dense_t[..points], params)?;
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

/// The point at time `s` (`t_1 <= s <= t_2`) of the interval from key
/// `(p_1, t_1)` to key `(p_2, t_2)` of the auxiliary curve a refined
/// interpolation takes its extra points from: a spherical Catmull-Rom curve
/// (Barry & Goldman's pyramid, with slerp for the linear interpolations and
/// extrapolations and the keys' own times), through the keys before
/// (`prev`) and after (`next`) where they exist (quadratic in the first and
/// last interval of an open curve, the geodesic when there are two points).
/// It passes through `p_1` at `t_1` and `p_2` at `t_2`. Where a level of
/// the pyramid would slerp between near-antipodal points, or the point
/// strays further from the geodesic than the interval is long, the
/// geodesic's point is taken instead.
fn auxiliary_point(
    prev: Option<Key<'_>>,
    (p1, t1): Key<'_>,
    (p2, t2): Key<'_>,
    next: Option<Key<'_>>,
    s: f64,
    out: &mut [f64],
) {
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
    if !slerp(p1, p2, (s - t1) / (t2 - t1), &mut geodesic) {
        // Unreachable: the caller refuses antipodal neighbours.
        geodesic.copy_from_slice(p1);
    }
    let mut a1 = vec![0.0; dim];
    let mut a3 = vec![0.0; dim];
    let mut b1 = vec![0.0; dim];
    let mut b2 = vec![0.0; dim];
    // The pyramid's levels: a1, geodesic, a3 (the keys' own arcs), then b1
    // and b2 (over two intervals), then their blend over this one.
    let left = prev.is_some_and(|(p0, t0)| {
        lerp(p0, t0, p1, t1, &mut a1) && lerp(&a1, t0, &geodesic, t2, &mut b1)
    });
    let right = next.is_some_and(|(p3, t3)| {
        lerp(p2, t2, p3, t3, &mut a3) && lerp(&geodesic, t1, &a3, t3, &mut b2)
    });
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
