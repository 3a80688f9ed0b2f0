//! The CPU engine: evaluates a [`CurveBatch`] or [`AverageBatch`] in `f64`
//! (A2 by default), in parallel, with output in the same shape as the GPU
//! engine's so that the two compare sample by sample.
//!
//! The output array is cut into chunks of [`CHUNK`] consecutive samples that
//! run in parallel (rayon). Inside a chunk, each sample of the same curve as
//! its predecessor starts from the predecessor's answer (neighbouring samples
//! are close, so A2 needs one or two iterations fewer than from the
//! Euclidean mean); the first sample of each curve and of each chunk starts
//! from the normalised Euclidean mean.
//!
//! Every sample is checked for an open hemisphere (a quick test on the mean,
//! then Wolfe's algorithm), so batches built from arbitrary data get
//! [`Status::IllPosed`] where no average exists, never a NaN.

use rayon::prelude::*;

use crate::average::solve;
use crate::batch::{AverageBatch, BatchOutput, CurveBatch, SampleCursor, Status};
use crate::curve::{SampleKernel, SampleScratch};
use crate::dim::{Const, Dim};
use crate::error::Error;
use crate::hemisphere::{find_hemisphere, Hemisphere};
use crate::iteration::Iteration;

/// Samples per parallel work item.
pub const CHUNK: usize = 2048;

/// Evaluates every sample of `batch`.
pub fn evaluate_curves(batch: &CurveBatch, params: &Iteration) -> BatchOutput {
    evaluate_curve_range(batch, 0..batch.len(), params)
}

/// Evaluates samples `range` of `batch` (for streaming a huge batch in
/// pieces); the output holds `range.len()` samples.
pub fn evaluate_curve_range(
    batch: &CurveBatch,
    range: std::ops::Range<usize>,
    params: &Iteration,
) -> BatchOutput {
    let mut out = BatchOutput::with_len(range.len());
    let start = range.start;
    out.points
        .par_chunks_mut(CHUNK)
        .zip(out.status.par_chunks_mut(CHUNK))
        .zip(out.iterations.par_chunks_mut(CHUNK))
        .enumerate()
        .for_each(|(c, ((pts, st), its))| {
            let first = start + c * CHUNK;
            let mut scratch = SampleScratch::default();
            let mut history = History::default();
            let mut cursor = SampleCursor::default();
            for j in 0..pts.len() {
                let i = first + j;
                let (curve, t) = cursor.sample(batch, i);
                let even = i < batch.even_len();
                let warm = history.predict(curve, even);
                let (p, s, n) = sample_with(batch, (curve, t), warm.as_ref(), params, &mut scratch);
                pts[j] = p;
                st[j] = s;
                its[j] = n;
                history.record(curve, even, s == Status::Converged, p);
            }
        });
    out
}

/// The last converged samples of the curve being swept, for warm starts.
///
/// Evenly spaced samples `s(t_(j-4)) .. s(t_(j-1))` predict
/// `s(t_j) ~ 4 s(t_(j-1)) - 6 s(t_(j-2)) + 4 s(t_(j-3)) - s(t_(j-4))` (cubic
/// extrapolation, exact for cubic polynomials): inside a knot span of a
/// cubic curve the error is the small fourth-order part of the spherical
/// curve. For a thousand samples of the benchmark's 12-point curves the
/// first Newton step (about the start's miss) was below `1e-9` rad for 80%
/// of the samples and above `1e-8` for 6% (measured once), so one Newton
/// step usually lands within rounding of the answer and the quadratic
/// bound accepts it with no second evaluation (`average::solve`).
/// Quadratic extrapolation missed by about `1e-6` rad and needed two
/// evaluations. Where the stencil straddles a knot (the third derivative
/// jumps) the error is `O(h^3)` again, as before. Fewer samples, or explicit `(curve, t)` pairs
/// (arbitrary order), warm start from the last sample alone.
#[derive(Debug, Default)]
struct History {
    curve: u32,
    even: bool,
    len: usize,
    last: [[f64; 4]; 4],
}

impl History {
    fn predict(&self, curve: u32, even: bool) -> Option<[f64; 4]> {
        if self.len == 0 || self.curve != curve || self.even != even {
            return None;
        }
        let [a, b, c, d] = &self.last;
        if !even || self.len < 4 {
            return Some(*a);
        }
        let mut q = [0.0; 4];
        for k in 0..4 {
            q[k] = 4.0 * (a[k] + c[k]) - 6.0 * b[k] - d[k];
        }
        Some(q)
    }

    fn record(&mut self, curve: u32, even: bool, converged: bool, p: [f64; 4]) {
        if !converged {
            self.len = 0;
            return;
        }
        if self.len == 0 || self.curve != curve || self.even != even {
            self.len = 0;
            self.curve = curve;
            self.even = even;
        }
        self.last = [p, self.last[0], self.last[1], self.last[2]];
        self.len = (self.len + 1).min(4);
    }
}

/// Evaluates output sample `i` of `batch`, starting from `warm` if given.
/// Returns the point (padded to 4 coordinates), its status and iterations.
pub fn evaluate_sample(
    batch: &CurveBatch,
    i: usize,
    warm: Option<&[f64; 4]>,
    params: &Iteration,
) -> ([f64; 4], Status, u32) {
    sample_with(
        batch,
        batch.sample(i),
        warm,
        params,
        &mut SampleScratch::default(),
    )
}

fn sample_with(
    batch: &CurveBatch,
    (c, t): (u32, f64),
    warm: Option<&[f64; 4]>,
    params: &Iteration,
    scratch: &mut SampleScratch,
) -> ([f64; 4], Status, u32) {
    let desc = &batch.curves[c as usize];
    let knots = batch.curve_knots(desc);
    let pts = &batch.points[desc.point_offset as usize..][..desc.point_count as usize];
    let count = desc.point_count as usize;
    let degree = desc.degree as usize;
    macro_rules! run {
        ($n:literal) => {{
            let kernel = SampleKernel::new(Const::<$n>, params);
            let w = warm.map(|w| &w[..$n]);
            let r = kernel.eval(scratch, knots, degree, count, |j| &pts[j][..$n], t, w, true);
            finish(r.map(|s| (pad(&s.point), s.converged, s.iterations)))
        }};
    }
    if desc.dim == 3 {
        run!(3)
    } else {
        run!(4)
    }
}

fn pad(p: &[f64]) -> [f64; 4] {
    let mut q = [0.0; 4];
    q[..p.len()].copy_from_slice(p);
    q
}

fn finish(r: Result<([f64; 4], bool, usize), Error>) -> ([f64; 4], Status, u32) {
    match r {
        Ok((p, true, n)) => (p, Status::Converged, n as u32),
        Ok((p, false, n)) => (p, Status::NotConverged, n as u32),
        Err(_) => ([0.0; 4], Status::IllPosed, 0),
    }
}

/// Evaluates every average of `batch`, one output per point set.
pub fn evaluate_averages(batch: &AverageBatch, params: &Iteration) -> BatchOutput {
    let mut out = BatchOutput::with_len(batch.len());
    out.points
        .par_iter_mut()
        .zip(out.status.par_iter_mut())
        .zip(out.iterations.par_iter_mut())
        .enumerate()
        .with_min_len(64)
        .for_each(|(i, ((p, s), n))| {
            (*p, *s, *n) = evaluate_average_set(batch, i, params);
        });
    out
}

/// Evaluates point set `set` of `batch`.
pub fn evaluate_average_set(
    batch: &AverageBatch,
    set: usize,
    params: &Iteration,
) -> ([f64; 4], Status, u32) {
    let desc = &batch.sets[set];
    let range = desc.point_offset as usize..(desc.point_offset + desc.point_count) as usize;
    let (pts, w) = (&batch.points[range.clone()], &batch.weights[range]);
    // The solver and the hemisphere test take the points flat, `$n`
    // coordinates each: on `S^3` the padded rows are that already, so a
    // large set is not copied (issue 24 item 5: 24 bytes a point less);
    // on `S^2` they are copied without the padding.
    let copied: Vec<f64>;
    let flat: &[f64] = if desc.dim == 3 {
        copied = pts.iter().flat_map(|p| p[..3].iter().copied()).collect();
        &copied
    } else {
        bytemuck::cast_slice(pts)
    };
    macro_rules! run {
        ($n:literal) => {{
            let d = Const::<$n>;
            let flat = &flat[..pts.len() * $n];
            let mut mean = d.vector();
            for (p, &wi) in flat.chunks_exact($n).zip(w) {
                for k in 0..$n {
                    mean[k] += wi * p[k];
                }
            }
            let r = match find_hemisphere(flat, $n, |i| w[i] > 0.0, Some(&mean)) {
                Hemisphere::None { margin } => Err(Error::IllPosed { margin }),
                Hemisphere::Open { centre, .. } => {
                    let mut q = d.vector();
                    q.copy_from_slice(&centre);
                    let s = solve(
                        d,
                        flat,
                        w,
                        q,
                        params.algorithm,
                        params.tolerance,
                        params.max_iterations,
                        None,
                    );
                    Ok((pad(&s.point), s.converged, s.iterations))
                }
            };
            finish(r)
        }};
    }
    if desc.dim == 3 {
        run!(3)
    } else {
        run!(4)
    }
}
