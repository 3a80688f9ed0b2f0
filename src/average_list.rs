//! Lists of point sets of any dimension, each averaged with its own
//! `Result` ([`Engine::evaluate_average_list`]): the sets the batch layout
//! holds go through one [`AverageBatch`] on the engine, the others through
//! [`weighted_average`] on the CPU (`f64`, in parallel).
//!
//! The routing rule: a set goes through the batch when its points have 3
//! or 4 coordinates (`S^2`, `S^3`) and the batch takes it (non-zero points,
//! non-negative weights with a positive sum, as [`AverageBatch::push`]
//! checks); a set on `S^2` or `S^3` the batch refuses gets the batch's
//! reason as its error. The residual `|sum_i w_i log_q(p_i)|` is computed in
//! `f64` at the returned point whichever engine found it.

use rayon::prelude::*;

use crate::average::{normalize_point_into, normalize_weights_into, weighted_average, Average};
use crate::batch::{AverageBatch, AverageDesc};
use crate::engine::Engine;
use crate::error::{Error, Result};
use crate::iteration::Iteration;
use crate::limits::MAX_SAMPLES as MAX_INDEX;
use crate::location::Location;
use crate::policy::UsedBackend;

/// One point set of a list for [`Engine::evaluate_average_list`]:
/// `points.len() / dim` points of `dim` coordinates each, row after row (not
/// necessarily unit vectors: they are normalised), and one weight per point
/// (`None`: equal weights).
///
/// ```
/// use sphspline::{AverageRequest, Backend, Engine, Iteration};
/// let engine = Engine::new(Backend::Cpu)?;
/// // Weights 1 and 2 on the ends of a quarter circle: on a great circle the
/// // spherical average is the weighted mean angle, 2/3 of 90 degrees.
/// let ends = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0];
/// let r = AverageRequest { points: &ends, dim: 3, weights: Some(&[1.0, 2.0]) };
/// let out = engine.evaluate_average_list(&[r], &Iteration::default())?;
/// let p = &out.averages[0].as_ref().unwrap().point;
/// let a = std::f64::consts::FRAC_PI_3;
/// assert!((p[0] - a.cos()).abs() < 1e-15 && (p[1] - a.sin()).abs() < 1e-15);
/// # Ok::<(), sphspline::Error>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AverageRequest<'a> {
    /// The points, row-major.
    pub points: &'a [f64],
    /// Coordinates per point (`d + 1` on `S^d`, at least 2).
    pub dim: usize,
    /// The weights, one per point; `None` for equal weights.
    pub weights: Option<&'a [f64]>,
}

/// What [`Engine::evaluate_average_list`] returns, in the order the sets
/// were given ([`Engine::evaluate_average_list_until_error`]: the sets up
/// to the first without an average).
///
/// ```
/// use sphspline::{AverageRequest, Backend, Engine, Error, Iteration, Location};
/// let engine = Engine::new(Backend::Cpu)?;
/// let good = [0.0, 0.0, 1.0, 0.0, 1.0, 0.0];
/// let bad = [0.0, 0.0, 1.0, 0.0, 0.0, 0.0]; // its point 1 is the zero vector
/// let sets = [&good, &bad].map(|p| AverageRequest { points: p, dim: 3, weights: None });
/// let out = engine.evaluate_average_list(&sets, &Iteration::default())?;
/// // One bad set loses nothing of the others, and its error says where it is.
/// assert_eq!((out.averages.len(), out.batched.len()), (2, 2));
/// assert!(out.averages[0].as_ref().unwrap().residual < 1e-15);
/// let e = out.averages[1].as_ref().unwrap_err();
/// assert_eq!(e.locations(), [&Location::Average { index: 1 }]);
/// assert_eq!(e.root(), &Error::ZeroVector { index: 1 });
/// # Ok::<(), sphspline::Error>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct AverageList {
    /// Per set: its average (with iterations and residual), or why it has
    /// none (located at [`Location::Average`] with the set's index in the
    /// list). One bad set loses nothing of the others.
    pub averages: Vec<Result<Average>>,
    /// Whether each set went through the batch.
    pub batched: Vec<bool>,
    /// The engine that ran the batch ([`UsedBackend::Cpu`] when no set went
    /// through it); the sets outside it ran on the CPU.
    pub backend: UsedBackend,
    /// Why the batch, large enough for the GPU, ran on the CPU, if it did
    /// (as [`Ran::handoff`](crate::Ran::handoff)).
    pub handoff: Option<String>,
}

/// The points of `r` as rows, or why they are not a point set.
fn rows<'a>(r: &AverageRequest<'a>) -> Result<Vec<&'a [f64]>> {
    if r.dim < 2 {
        return Err(Error::DimensionTooSmall { found: r.dim });
    }
    whole_rows(r)
}

/// The points of `r` as rows of `r.dim` coordinates (none when it has no
/// coordinates), or why they are not whole rows; the dimension itself is
/// left to the caller.
fn whole_rows<'a>(r: &AverageRequest<'a>) -> Result<Vec<&'a [f64]>> {
    if r.points.is_empty() {
        return Ok(Vec::new());
    }
    if r.dim == 0 || !r.points.len().is_multiple_of(r.dim) {
        return Err(Error::InvalidParameter(format!(
            "{} coordinates are not a whole number of points of {} coordinates",
            r.points.len(),
            r.dim
        )));
    }
    Ok(r.points.chunks_exact(r.dim).collect())
}

/// The weights of `r`: its own, or equal ones for `n` points.
fn weights_of<'a>(r: &AverageRequest<'a>, n: usize) -> std::borrow::Cow<'a, [f64]> {
    match r.weights {
        Some(w) => std::borrow::Cow::Borrowed(w),
        None => std::borrow::Cow::Owned(vec![1.0; n]),
    }
}

impl AverageBatch {
    /// Adds the set `r` as [`AverageBatch::push`] adds its rows and its
    /// weights (equal ones when it has none): its index in the batch, or
    /// why the batch refuses it, located at [`Location::Average`] with that
    /// index. Coordinates that are not a whole number of points of `r.dim`
    /// are refused here; a set in a dimension other than 3 or 4, without
    /// points, or with points or weights the batch does not take, by
    /// [`AverageBatch::push`] with its own reason.
    ///
    /// ```
    /// use sphspline::{AverageRequest};
    /// use sphspline::batch::AverageBatch;
    /// let mut batch = AverageBatch::new();
    /// let pts = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0];
    /// let r = AverageRequest { points: &pts, dim: 3, weights: None };
    /// assert_eq!(batch.push_request(&r).unwrap(), 0);
    /// let mut same = AverageBatch::new();
    /// same.push(&[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], &[1.0, 1.0]).unwrap();
    /// assert_eq!(batch, same);
    /// let on_s4 = AverageRequest { points: &[1.0; 5], dim: 5, weights: None };
    /// assert!(batch.push_request(&on_s4).is_err());
    /// ```
    ///
    /// # Errors
    /// As [`AverageBatch::push`], and [`Error::InvalidParameter`] for
    /// coordinates that are not whole points.
    pub fn push_request(&mut self, r: &AverageRequest) -> Result<u32> {
        let set = self.len();
        let pts = whole_rows(r).map_err(|e| e.at(Location::Average { index: set }))?;
        self.push(&pts, &weights_of(r, pts.len()))
    }
}

impl AverageBatch {
    /// The batch of the sets of `sets` in 3 or 4 coordinates, checked and
    /// normalised as [`AverageBatch::push`] does, in parallel chunks and
    /// without an allocation per set, with which sets it holds and which
    /// it refuses and why. The points of a refused set keep their place in
    /// the batch's buffers, unused.
    ///
    /// # Errors
    /// Only a batch too large as a whole (the point count beyond
    /// [`crate::MAX_SAMPLES`]).
    pub(crate) fn from_requests(sets: &[AverageRequest]) -> Result<Taken> {
        AverageBatch::from_sets(sets.len(), |i| sets[i])
    }

    /// [`AverageBatch::from_requests`] of the `m` sets `set(0)`, ...,
    /// `set(m - 1)`.
    pub(crate) fn from_sets<'a>(
        m: usize,
        set: impl Fn(usize) -> AverageRequest<'a> + Sync,
    ) -> Result<Taken> {
        let count = |r: &AverageRequest| match r.dim {
            3 | 4 => r.points.len() / r.dim,
            _ => 0,
        };
        let counts: Vec<usize> = (0..m).map(|i| count(&set(i))).collect();
        let total = counts.iter().fold(0usize, |t, &c| t.saturating_add(c));
        if total > MAX_INDEX {
            return Err(Error::InvalidParameter(format!(
                "batch too large: the point count exceeds {MAX_INDEX} entries"
            )));
        }
        // Zeroed buffers come from the allocator untouched (calloc), so
        // their pages are first written, in parallel, by the chunks below.
        let mut points = vec![[0.0; 4]; total];
        let mut weights = vec![0.0; total];
        // Runs of consecutive sets of about SETS_CHUNK_POINTS points (at
        // least one set each), with their parts of the buffers.
        let mut chunks = Vec::new();
        let (mut ps, mut ws) = (&mut points[..], &mut weights[..]);
        let mut start = 0;
        while start < m {
            let (mut end, mut len) = (start, 0);
            while end < m && (end == start || len + counts[end] <= SETS_CHUNK_POINTS) {
                len += counts[end];
                end += 1;
            }
            let (p, p_rest) = std::mem::take(&mut ps).split_at_mut(len);
            let (w, w_rest) = std::mem::take(&mut ws).split_at_mut(len);
            (ps, ws) = (p_rest, w_rest);
            chunks.push((start, end, p, w));
            start = end;
        }
        // The refusals only (usually none), in order.
        let refused: Vec<(usize, Error)> = chunks
            .into_par_iter()
            .flat_map_iter(|(start, end, p, w)| {
                let mut at = 0;
                let mut bad = Vec::new();
                for (i, &n) in counts.iter().enumerate().take(end).skip(start) {
                    let r = &set(i);
                    let (pi, wi) = (&mut p[at..at + n], &mut w[at..at + n]);
                    at += n;
                    if matches!(r.dim, 3 | 4)
                        && let Err(e) = fill_set(r, pi, wi)
                    {
                        bad.push((i, e.at(Location::Average { index: i })));
                    }
                }
                bad
            })
            .collect();
        let mut batch = AverageBatch {
            sets: Vec::new(),
            points,
            weights,
        };
        let mut in_batch = Vec::new();
        let (mut offset, mut next_refused) = (0, refused.iter().map(|(i, _)| *i).peekable());
        for (i, &n) in counts.iter().enumerate() {
            let dim = set(i).dim;
            let first = offset;
            offset += n;
            if next_refused.next_if_eq(&i).is_some() || !matches!(dim, 3 | 4) {
                continue;
            }
            batch.sets.push(AverageDesc {
                point_offset: first as u32,
                point_count: n as u32,
                dim: dim as u32,
                _pad: 0,
            });
            in_batch.push(i);
        }
        Ok(Taken {
            batch,
            in_batch,
            refused,
        })
    }
}

/// What [`AverageBatch::from_requests`] made of a list of sets.
pub(crate) struct Taken {
    /// The batch of the sets it holds.
    pub batch: AverageBatch,
    /// For each set of the batch, its index in the list.
    pub in_batch: Vec<usize>,
    /// The sets in 3 or 4 coordinates it refuses, by index in the list
    /// (ascending), and why (located at [`Location::Average`] with that
    /// index). The sets in other dimensions are in neither.
    pub refused: Vec<(usize, Error)>,
}

/// Points per parallel chunk of [`AverageBatch::from_requests`]: large
/// enough that a chunk's work (about 20 ns a point) dwarfs handing it to a
/// thread.
const SETS_CHUNK_POINTS: usize = 8192;

/// Checks and normalises the set `r` (3 or 4 coordinates) into `pts` (its
/// points, padded to 4 coordinates) and `wts` (its weights, normalised to
/// sum 1), with the checks and errors of [`AverageBatch::push`].
fn fill_set(r: &AverageRequest, pts: &mut [[f64; 4]], wts: &mut [f64]) -> Result<()> {
    if !r.points.len().is_multiple_of(r.dim) {
        return Err(Error::InvalidParameter(format!(
            "{} coordinates are not a whole number of points of {} coordinates",
            r.points.len(),
            r.dim
        )));
    }
    if pts.is_empty() {
        return Err(Error::Empty);
    }
    if let Some(w) = r.weights.filter(|w| w.len() != pts.len()) {
        return Err(Error::LengthMismatch {
            points: pts.len(),
            weights: w.len(),
        });
    }
    // The dimension as a constant, so that the loops over coordinates unroll.
    fn points<const D: usize>(from: &[f64], pts: &mut [[f64; 4]]) -> Result<()> {
        for (j, (p, from)) in pts.iter_mut().zip(from.chunks_exact(D)).enumerate() {
            normalize_point_into(from, D, j, &mut p[..D])?;
        }
        Ok(())
    }
    match r.dim {
        3 => points::<3>(r.points, pts)?,
        _ => points::<4>(r.points, pts)?,
    }
    match r.weights {
        Some(w) => normalize_weights_into(w, wts),
        // Equal weights: n ones sum to n exactly, so normalize_weights_into
        // would give each 1 * (1 / n), this very number.
        None => {
            wts.fill(1.0 / pts.len() as f64);
            Ok(())
        }
    }
}

impl Engine {
    /// Averages a list of point sets of any dimension, each with its own
    /// `Result`: the sets on `S^2` and `S^3` go through one
    /// [`AverageBatch`] on this engine (the GPU when its policy sends that
    /// much work there), the others through [`weighted_average`] on the CPU,
    /// in parallel; every set is iterated as `it`.
    ///
    /// ```
    /// use sphspline::{AverageRequest, Backend, Engine, Iteration, UsedBackend};
    /// let engine = Engine::new(Backend::Cpu).unwrap();
    /// let on_s2 = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0];
    /// // Two points on S^4: no batch holds them, the CPU averages them alone.
    /// let on_s4 = [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0];
    /// // Antipodal points have no average.
    /// let antipodal = [1.0, 0.0, 0.0, -1.0, 0.0, 0.0];
    /// let out = engine
    ///     .evaluate_average_list(&[
    ///         AverageRequest { points: &on_s2, dim: 3, weights: None },
    ///         AverageRequest { points: &on_s4, dim: 5, weights: Some(&[1.0, 1.0]) },
    ///         AverageRequest { points: &antipodal, dim: 3, weights: None },
    ///     ], &Iteration::default())
    ///     .unwrap();
    /// assert_eq!(out.batched, [true, false, true]);
    /// assert_eq!(out.backend, UsedBackend::Cpu);
    /// let h = 0.5f64.sqrt();
    /// let a = &out.averages[0].as_ref().unwrap().point;
    /// assert!((a[0] - h).abs() < 1e-15 && (a[1] - h).abs() < 1e-15);
    /// let b = &out.averages[1].as_ref().unwrap().point;
    /// assert!((b[0] - h).abs() < 1e-15 && (b[4] - h).abs() < 1e-15);
    /// assert!(out.averages[2].is_err());
    /// ```
    ///
    /// # Errors
    /// Only a failure of the whole call: a bad `it`, the GPU failing, or a
    /// batch beyond its limits. A set without an average ([`Error::IllPosed`]), one that
    /// does not converge ([`Error::NoConvergence`]) or bad input (a zero
    /// point, a weight count that does not match) is that set's error.
    pub fn evaluate_average_list(
        &self,
        sets: &[AverageRequest],
        it: &Iteration,
    ) -> Result<AverageList> {
        self.average_list(sets, it, false)
    }

    /// [`Engine::evaluate_average_list`] up to the first set without an
    /// average in the list's order: `averages` (and `batched`) hold the
    /// sets up to and including it, each exactly what
    /// [`Engine::evaluate_average_list`] gives it, or every set when all
    /// have one. The sets after the first that the batch refuses (a zero
    /// point, a weight count that does not match) are not evaluated, nor
    /// pushed; the sets before it are, as they must be to know whether one
    /// of them fails first. For a caller that stops at the first failure.
    ///
    /// ```
    /// use sphspline::{AverageRequest, Backend, Engine, Iteration};
    /// let engine = Engine::new(Backend::Cpu).unwrap();
    /// let it = Iteration::default();
    /// let zero = [1.0, 0.0, 0.0, 0.0, 0.0, 0.0];
    /// let good = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0];
    /// let mut sets = vec![AverageRequest { points: &zero, dim: 3, weights: None }];
    /// sets.extend([AverageRequest { points: &good, dim: 3, weights: None }; 1000]);
    /// let out = engine.evaluate_average_list_until_error(&sets, &it).unwrap();
    /// assert_eq!(out.averages.len(), 1);
    /// let all = engine.evaluate_average_list(&sets, &it).unwrap();
    /// assert_eq!(out.averages[0], all.averages[0]);
    /// ```
    ///
    /// # Errors
    /// As [`Engine::evaluate_average_list`]: only a failure of the whole
    /// call.
    pub fn evaluate_average_list_until_error(
        &self,
        sets: &[AverageRequest],
        it: &Iteration,
    ) -> Result<AverageList> {
        self.average_list(sets, it, true)
    }

    /// Averages the sets on the GPU engine and on the CPU engine, both
    /// iterated as `it`, and compares them: the check that the GPU's
    /// answers are the CPU's to the precision asked for. The sets must lie
    /// on `S^2` or `S^3` (the GPU's batch layout).
    ///
    /// # Errors
    /// [`Error::NoAdapter`] without a GPU (or with [`Backend::Cpu`](crate::Backend::Cpu));
    /// a set the batch does not take (another dimension, a zero point, a
    /// weight count that does not match), located at its index; GPU
    /// failures.
    pub fn validate_average_list(
        &self,
        sets: &[AverageRequest],
        it: &Iteration,
    ) -> Result<crate::engine::ValidationReport> {
        it.check()?;
        if let Some((i, r)) = sets
            .iter()
            .enumerate()
            .find(|(_, r)| !matches!(r.dim, 3 | 4))
        {
            return Err(Error::InvalidParameter(format!(
                "batches hold points on S^2 or S^3 (3 or 4 coordinates), got {}",
                r.dim
            ))
            .at(Location::Average { index: i }));
        }
        let taken = AverageBatch::from_requests(sets)?;
        if let Some((_, e)) = taken.refused.into_iter().next() {
            return Err(e);
        }
        self.validate_averages(&taken.batch, it)
    }

    /// [`Engine::evaluate_average_list`], or with `until_error`
    /// [`Engine::evaluate_average_list_until_error`].
    fn average_list(
        &self,
        sets: &[AverageRequest],
        it: &Iteration,
        until_error: bool,
    ) -> Result<AverageList> {
        it.check()?;
        let at = |i: usize, e: Error| e.at(Location::Average { index: i });
        let Taken {
            mut batch,
            mut in_batch,
            refused,
        } = AverageBatch::from_requests(sets)?;
        let mut averages: Vec<Option<Result<Average>>> = Vec::new();
        if in_batch.len() < sets.len() {
            averages.resize(sets.len(), None);
        }
        let mut batched = vec![false; sets.len()];
        // The sets evaluated: all, or those up to the first refused one.
        let mut end = sets.len();
        if until_error && let Some((first, _)) = refused.first() {
            end = first + 1;
            in_batch.retain(|&i| i < end);
            // Sets after it are checked but not evaluated.
            batch.sets.truncate(in_batch.len());
        }
        for (i, e) in refused.into_iter().take_while(|(i, _)| *i < end) {
            averages[i] = Some(Err(e));
        }
        for &i in &in_batch {
            batched[i] = true;
        }
        let (backend, handoff) = if in_batch.is_empty() {
            (UsedBackend::Cpu, None)
        } else {
            let out = self.evaluate_averages(&batch, it)?;
            let residuals = out.residuals().unwrap_or_default();
            // Made in parallel: a point's `Vec` each is most of the cost.
            let made: Vec<Result<Average>> = in_batch
                .par_iter()
                .enumerate()
                .map(|(k, &i)| match batch.error(&out, k, it) {
                    Some(e) => Err(at(i, e.root().clone())),
                    None => Ok(Average {
                        point: smallvec::SmallVec::from_slice(out.point(k)),
                        iterations: out.iterations()[k] as usize,
                        residual: residuals[k],
                    }),
                })
                .collect();
            if in_batch.len() == sets.len() {
                // Every set went through the batch, in order: `made` is the
                // whole list (no scatter, no per-set path).
                let mut averages = made;
                if until_error && let Some(k) = averages.iter().position(Result::is_err) {
                    averages.truncate(k + 1);
                    batched.truncate(k + 1);
                }
                return Ok(AverageList {
                    averages,
                    batched,
                    backend: out.backend(),
                    handoff: out.handoff,
                });
            }
            for (&i, a) in in_batch.iter().zip(made) {
                averages[i] = Some(a);
            }
            (out.backend(), out.handoff)
        };
        let rest: Vec<(usize, Result<Average>)> = (0..end)
            .into_par_iter()
            .filter(|&i| averages[i].is_none())
            .map(|i| {
                let r = &sets[i];
                let avg = rows(r).and_then(|pts| {
                    let w = weights_of(r, pts.len());
                    weighted_average(&pts, &w, it)
                });
                (i, avg.map_err(|e| at(i, e)))
            })
            .collect();
        for (i, r) in rest {
            averages[i] = Some(r);
        }
        if until_error {
            end = averages[..end]
                .iter()
                .position(|a| matches!(a, Some(Err(_))))
                .map_or(end, |k| k + 1);
            averages.truncate(end);
            batched.truncate(end);
        }
        Ok(AverageList {
            averages: averages
                .into_iter()
                .map(|a| a.expect("every set averaged"))
                .collect(),
            batched,
            backend,
            handoff,
        })
    }
}
