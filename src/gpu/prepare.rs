//! Preparation of a batch for the kernels: knots in the [`GpuKnot`] form,
//! the [`GpuEvenBlock`] search bounds, and the checks against GPU limits.

use super::*;

/// How finely the `f32` kernels must resolve what they read from a curve
/// batch, relative to the curve's shortest non-empty knot interval `h`: a
/// knot's `(hi, lo)` pair (in parameter and in sample-index units) must
/// carry it to within `KNOT_RESOLUTION * h`, so that the knot differences
/// the basis is built from are as accurate as their own `f32` rounding
/// (`2^-24`). Values are uploaded relative to the curve's domain start
/// (see [`GpuKnot`]), so the magnitude of the knots does not matter, only
/// the curve's length against its shortest interval: the pair carries about
/// 48 bits, so curves longer than about `2^24 h`, or leaving the `f32`
/// range, fail.
pub const KNOT_RESOLUTION: f64 = 1.0 / (1u64 << 24) as f64;

/// A curve batch as the curve kernel reads it ([`prepare_curves`]).
#[derive(Debug, Clone, PartialEq)]
pub struct PreparedCurves {
    /// The descriptors, with knot offsets into `knots` and
    /// [`CurveDesc::even_table`] set for the curves that need a table.
    pub curves: Vec<CurveDesc>,
    /// One run of [`GpuKnot`]s per curve.
    pub knots: Vec<GpuKnot>,
    /// The batch's explicit pairs in order, then the parameter tables: for
    /// each curve whose evenly spaced parameters the sample-index grid does
    /// not reproduce ([`even_grid_holds`]), one pair per evenly spaced
    /// sample, holding the CPU's own `f64` parameter `t_j`. All parameters
    /// relative to the curve's domain start.
    pub pairs: Vec<GpuSamplePair>,
}

/// Whether the kernel may compute curve `desc`'s evenly spaced samples from
/// their index: `t_j = lo + (hi - lo) j / (count - 1)` evaluated in `f64`
/// ([`even_param`], what the CPU evaluates and what the output reports)
/// differs from the exact grid point by up to about
/// `2^-53 (max(|lo|, |hi|) + 3 (hi - lo))`, while the kernel, working in
/// sample-index units, evaluates at the exact grid point. That is invisible
/// when the rounding is far below `KNOT_RESOLUTION * h` (`h` the shortest
/// knot interval); on a domain far from 0 compared with its spans (keyframe
/// times in Unix milliseconds, knots offset by `1e12`) it is not, and those
/// curves' parameters are uploaded instead (a table in
/// [`PreparedCurves::pairs`]).
pub fn even_grid_holds((lo, hi): (f64, f64), h: f64) -> bool {
    let rounding = f64::EPSILON * (lo.abs().max(hi.abs()) + 2.0 * (hi - lo));
    rounding <= KNOT_RESOLUTION * h
}

/// Why the `(hi, lo)` pair of `v` ([`split`]) cannot stand for it against
/// `scale` (a knot interval), if it cannot.
fn unrepresentable(v: f64, scale: f64) -> Option<&'static str> {
    let (hi, lo) = split(v);
    if !hi.is_finite() {
        Some("beyond the f32 range")
    } else if !((v - (hi as f64 + lo as f64)).abs() <= KNOT_RESOLUTION * scale) {
        Some(RESOLUTION)
    } else {
        None
    }
}

const RESOLUTION: &str = "not resolved in f32";

/// Whether the `f32` kernels can represent `batch`: knots and parameters
/// (both uploaded relative to their curve's domain start as `(hi, lo)`
/// pairs of `f32`) within the `f32` range and resolved to
/// [`KNOT_RESOLUTION`] of the curve's shortest knot interval (explicit
/// parameters: of their own span). Control points are unit vectors, always
/// representable; weights below the `f32` range round to 0, which changes
/// the answer by less than the weight itself.
///
/// # Errors
/// [`Error::InvalidParameter`] naming the curve and the knot, sample or
/// sample pair, the value, and the reason ("beyond the f32 range" or "not
/// resolved in f32"), and saying to use the CPU engine.
pub fn check_representable(batch: &CurveBatch) -> Result<()> {
    let refuse = |what: String, v: f64, why: &str, scale: f64, against: &str| {
        let against = if why == RESOLUTION {
            format!(" against {against}")
        } else {
            String::new()
        };
        Error::InvalidParameter(format!(
            "{what} {v:e} is {why}{against} ({scale:e}); the GPU engine computes in f32: use \
             the CPU engine"
        ))
    };
    for (c, desc) in batch.curves.iter().enumerate() {
        let knots = batch.curve_knots(desc);
        let (lo, hi) = batch.domain(desc);
        let h = shortest_interval(knots);
        let scale = desc.even_count.max(2) as f64 - 1.0;
        let h_x = h / (hi - lo) * scale;
        let grid = even_grid_holds((lo, hi), h);
        let shortest = "the curve's shortest knot interval";
        for (i, &u) in knots.iter().enumerate() {
            let k = gpu_knot(u, lo, hi, desc.even_count);
            let x = (u - lo) / (hi - lo) * scale;
            let why = unrepresentable(u - lo, h).or_else(|| {
                let x_ok = !grid
                    || desc.even_count == 0
                    || (x - (k.x_hi as f64 + k.x_lo as f64)).abs() <= KNOT_RESOLUTION * h_x
                    || k.x_lo == 0.0 && k.x_hi as f64 == k.first_even as f64;
                (!x_ok).then_some(if k.x_hi.is_finite() {
                    RESOLUTION
                } else {
                    "beyond the f32 range"
                })
            });
            if let Some(why) = why {
                return Err(refuse(format!("curve {c}, knot {i}:"), u, why, h, shortest));
            }
        }
        if !grid {
            // The table's parameters, checked as the knots are.
            let bad = (0..desc.even_count as usize)
                .into_par_iter()
                .find_first(|&j| {
                    unrepresentable(even_param((lo, hi), j, desc.even_count) - lo, h).is_some()
                });
            if let Some(j) = bad {
                let t = even_param((lo, hi), j, desc.even_count);
                let why = unrepresentable(t - lo, h).unwrap_or_default();
                return Err(refuse(
                    format!("curve {c}, sample {j}: t ="),
                    t,
                    why,
                    h,
                    shortest,
                ));
            }
        }
    }
    for (i, p) in batch.pairs.iter().enumerate() {
        let Some(desc) = batch.curves.get(p.curve as usize) else {
            continue; // reported by prepare_curves
        };
        let knots = batch.curve_knots(desc);
        let (k, n) = (desc.degree as usize, desc.point_count as usize);
        let s = crate::bspline::find_span(knots, k, n, p.t);
        let span = knots[s + 1] - knots[s];
        if let Some(why) = unrepresentable(p.t - batch.domain(desc).0, span) {
            return Err(refuse(
                format!("sample pair {i} (curve {}): t =", p.curve),
                p.t,
                why,
                span,
                "its knot span",
            ));
        }
    }
    Ok(())
}

/// The shortest non-empty interval between consecutive knots (infinite for
/// a knot vector without one, which the batch builder never makes).
fn shortest_interval(knots: &[f64]) -> f64 {
    knots
        .windows(2)
        .map(|w| w[1] - w[0])
        .filter(|&d| d > 0.0)
        .fold(f64::INFINITY, f64::min)
}

/// Checks a curve batch for the kernel and prepares what it reads
/// ([`PreparedCurves`]).
///
/// # Errors
/// [`Error::InvalidParameter`] naming the curve for a degree above
/// [`MAX_GPU_DEGREE`] or a descriptor inconsistent with the batch arrays,
/// naming the pair for a pair on a missing curve, and as
/// [`check_representable`] for what `f32` cannot represent.
pub fn prepare_curves(batch: &CurveBatch) -> Result<PreparedCurves> {
    let mut curves = Vec::with_capacity(batch.curves.len());
    let mut knots = Vec::with_capacity(batch.knots.len());
    let mut even_next = 0u64;
    for (c, desc) in batch.curves.iter().enumerate() {
        let bad = |why: String| Error::InvalidParameter(format!("curve {c}: {why}"));
        if desc.degree > MAX_GPU_DEGREE {
            return Err(bad(format!(
                "degree {} is above the GPU engine's maximum of {MAX_GPU_DEGREE}; use the CPU engine",
                desc.degree
            )));
        }
        let n_knots = desc.point_count as u64 + desc.degree as u64 + 1;
        if desc.dim != 3 && desc.dim != 4 {
            return Err(bad(format!("dimension {} (must be 3 or 4)", desc.dim)));
        }
        if desc.point_count <= desc.degree
            || desc.point_offset as u64 + desc.point_count as u64 > batch.points.len() as u64
            || desc.knot_offset as u64 + n_knots > batch.knots.len() as u64
            || desc.even_offset as u64 != even_next
        {
            return Err(bad("descriptor does not match the batch arrays".into()));
        }
        even_next += desc.even_count as u64;
        let mut gpu_desc = *desc;
        gpu_desc.knot_offset = knots.len() as u32;
        gpu_desc.even_table = 0;
        curves.push(gpu_desc);
        let (lo, hi) = batch.domain(desc);
        for &u in batch.curve_knots(desc) {
            knots.push(gpu_knot(u, lo, hi, desc.even_count));
        }
    }
    if even_next != batch.even_len() as u64 {
        return Err(Error::InvalidParameter(
            "the curves' evenly spaced sample counts do not add up to the batch's".into(),
        ));
    }
    if let Some(i) = batch
        .pairs
        .iter()
        .position(|p| p.curve as usize >= batch.curves.len())
    {
        return Err(Error::InvalidParameter(format!(
            "sample pair {i}: curve {} does not exist",
            batch.pairs[i].curve
        )));
    }
    check_representable(batch)?;
    let pair = |curve: u32, t: f64, lo: f64| {
        let (t_hi, t_lo) = split(t - lo);
        GpuSamplePair { curve, t_hi, t_lo }
    };
    let mut pairs: Vec<GpuSamplePair> = batch
        .pairs
        .par_iter()
        .map(|p| {
            pair(
                p.curve,
                p.t,
                batch.domain(&batch.curves[p.curve as usize]).0,
            )
        })
        .collect();
    for (c, desc) in batch.curves.iter().enumerate() {
        let domain = batch.domain(desc);
        if desc.even_count == 0
            || even_grid_holds(domain, shortest_interval(batch.curve_knots(desc)))
        {
            continue;
        }
        // 1 + the index of the table's first entry (0: no table); the
        // batch's sample count fits u32 (checked when the batch was built).
        curves[c].even_table = u32::try_from(pairs.len() + 1).map_err(|_| {
            Error::BatchTooLarge(format!(
                "curve {c}: the parameter tables exceed {} entries",
                u32::MAX
            ))
        })?;
        let count = desc.even_count;
        pairs.par_extend(
            (0..count as usize)
                .into_par_iter()
                .map(|j| pair(c as u32, even_param(domain, j, count), domain.0)),
        );
    }
    Ok(PreparedCurves {
        curves,
        knots,
        pairs,
    })
}

/// The kernel's knot span for evenly spaced sample `j` of curve `desc` (a
/// prepared descriptor: `knot_offset` into the prepared `knots`), the rule of
/// `find_span` in `shaders/curve.wgsl` and of the CPU: the largest `s` in
/// `k..=n` with `u_s <= t_j` (compared through `first_even`, exactly as the
/// CPU compares), and at the end of the domain the last non-empty span.
pub(super) fn even_span(desc: &CurveDesc, knots: &[GpuKnot], j: u32) -> u32 {
    let (k, n) = (desc.degree as usize, desc.point_count as usize - 1);
    let u = &knots[desc.knot_offset as usize..][..n + 2];
    let pair = |s: usize| (u[s].u_hi, u[s].u_lo);
    let s = if u[n + 1].first_even <= j {
        (k + 1..=n)
            .rev()
            .find(|&s| pair(s) != pair(n + 1))
            .unwrap_or(k)
    } else {
        let below = u.partition_point(|x| x.first_even <= j);
        below.saturating_sub(1).clamp(k, n)
    };
    s as u32
}

/// The kernel's block table for a batch with `even_total` evenly spaced
/// samples, from the prepared descriptors and knots ([`prepare_curves`]):
/// one [`GpuEvenBlock`] per [`EVEN_BLOCK`] samples.
pub fn even_blocks(
    curves: &[CurveDesc],
    knots: &[GpuKnot],
    even_total: usize,
) -> Vec<GpuEvenBlock> {
    let curve_of = |i: u32| curves.partition_point(|c| c.even_offset <= i) - 1;
    let block = EVEN_BLOCK as usize;
    (0..even_total.div_ceil(block))
        .into_par_iter()
        .map(|b| {
            let first = (b * block) as u32;
            let last = ((b + 1) * block).min(even_total) as u32 - 1;
            let (lo, hi) = (curve_of(first), curve_of(last));
            let (span_lo, span_hi) = if lo == hi {
                let d = &curves[lo];
                (
                    even_span(d, knots, first - d.even_offset),
                    even_span(d, knots, last - d.even_offset),
                )
            } else {
                (0, 0)
            };
            GpuEvenBlock {
                curve_lo: lo as u32,
                curve_hi: hi as u32,
                span_lo,
                span_hi,
            }
        })
        .collect()
}

/// `(hi, lo)` with `hi = x` rounded to `f32` and `lo` the rest rounded:
/// `hi + lo` carries about 48 bits of `x`.
pub(super) fn split(x: f64) -> (f32, f32) {
    let hi = x as f32;
    (hi, (x - hi as f64) as f32)
}

/// The [`GpuKnot`] for knot `u` of a curve with domain `[lo, hi]` and
/// `count` evenly spaced samples.
pub(super) fn gpu_knot(u: f64, lo: f64, hi: f64, count: u32) -> GpuKnot {
    // First sample j in 0..=count with u <= t_j: t_j is non-decreasing in j,
    // so a binary search with the CPU's own even_param finds it.
    let (mut a, mut b) = (0u32, count);
    while a < b {
        let mid = a + (b - a) / 2;
        if u <= even_param((lo, hi), mid as usize, count) {
            b = mid;
        } else {
            a = mid + 1;
        }
    }
    let first = a;
    let scale = count.max(2) as f64 - 1.0;
    let x = if first < count && even_param((lo, hi), first as usize, count) == u {
        // The knot is sample `first`'s parameter: make the difference 0 exactly.
        first as f64
    } else {
        (u - lo) / (hi - lo) * scale
    };
    let (u_hi, u_lo) = split(u - lo);
    let (x_hi, x_lo) = split(x);
    GpuKnot {
        u_hi,
        u_lo,
        x_hi,
        x_lo,
        first_even: first,
        _pad: [0; 3],
    }
}

pub(super) fn check_average_batch(batch: &AverageBatch) -> Result<()> {
    if batch.weights.len() != batch.points.len() {
        return Err(Error::InvalidParameter(format!(
            "average batch has {} points but {} weights",
            batch.points.len(),
            batch.weights.len()
        )));
    }
    for (s, d) in batch.sets.iter().enumerate() {
        if (d.dim != 3 && d.dim != 4)
            || d.point_offset as u64 + d.point_count as u64 > batch.points.len() as u64
        {
            return Err(Error::InvalidParameter(format!(
                "average {s}: descriptor does not match the batch arrays"
            )));
        }
    }
    Ok(())
}

/// The `f64` polish's supports for curve samples `range` of `batch`: for
/// each, the `degree + 1` control points of its knot span and their basis
/// values, found exactly as the CPU engine finds them (`find_span`,
/// `basis_funs` in `f64`), `stride` weights per sample.
pub(super) fn curve_polish_items(
    batch: &CurveBatch,
    range: std::ops::Range<usize>,
    stride: usize,
) -> (Vec<GpuPolishItem>, Vec<f64>) {
    let mut weights = vec![0.0; range.len() * stride];
    let items = weights
        .par_chunks_mut(stride)
        .zip(range.into_par_iter())
        .enumerate()
        .map(|(local, (w, i))| {
            let (c, t) = batch.sample(i);
            let desc = &batch.curves[c as usize];
            let knots = batch.curve_knots(desc);
            let (k, n) = (desc.degree as usize, desc.point_count as usize);
            let span = crate::bspline::find_span(knots, k, n, t);
            crate::bspline::basis_funs(knots, k, span, t, &mut w[..k + 1]);
            GpuPolishItem {
                point_offset: (desc.point_offset as usize + span - k) as u32,
                point_count: k as u32 + 1,
                weight_offset: (local * stride) as u32,
                dim: desc.dim,
            }
        })
        .collect();
    (items, weights)
}

/// The `f64` polish's supports for point sets `range` of `batch` (their
/// points and normalised weights, uploaded once for the batch).
pub(super) fn average_polish_items(
    batch: &AverageBatch,
    range: std::ops::Range<usize>,
) -> Vec<GpuPolishItem> {
    batch.sets[range]
        .iter()
        .map(|d| GpuPolishItem {
            point_offset: d.point_offset,
            point_count: d.point_count,
            weight_offset: d.point_offset,
            dim: d.dim,
        })
        .collect()
}
