//! The batch description: many curves (and many independent averages) laid
//! out flat, read alike by the CPU engine and the GPU engine.
//!
//! A [`CurveBatch`] holds curves of any length, degree and knot vector, on
//! `S^2` or `S^3`, side by side: control points in one array (every point
//! padded to 4 coordinates, `w = 0` on `S^2`), knots in another, and one
//! [`CurveDesc`] per curve with offsets into both. The samples wanted come in
//! two regions of one output array:
//!
//! 1. *evenly spaced*: curve `c` asks for `even_count` samples at
//!    `t_j = lo + (hi - lo) j / (even_count - 1)` over its domain `[lo, hi]`
//!    (both ends included; one sample sits at `lo`). Nothing but the count is
//!    stored: both engines derive `t_j` from the sample index. These samples
//!    come first, curve after curve.
//! 2. *explicit pairs* `(curve, t)`, in the order given, after all evenly
//!    spaced samples.
//!
//! An [`AverageBatch`] holds independent point sets with weights, one output
//! per set.
//!
//! The `#[repr(C)]` structs here are uploaded to the GPU as they are; each
//! names its WGSL twin in `shaders/`, and a test checks that the sizes naga
//! computes for the WGSL structs equal `size_of` here.

use bytemuck::{Pod, Zeroable};

use crate::average::{prepare_point, prepare_weights, weighted_average};
pub use crate::bspline::even_param;
use crate::bspline::KnotVector;
use crate::error::{Error, Result};
use crate::iteration::Iteration;
use crate::location::Location;
use crate::policy::UsedBackend;

/// One curve of a batch. WGSL twin: `CurveDesc` in `shaders/layout.wgsl`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Pod, Zeroable)]
pub struct CurveDesc {
    /// Index of the first control point in [`CurveBatch::points`].
    pub point_offset: u32,
    /// Number of control points `n + 1`.
    pub point_count: u32,
    /// Index of the first knot in [`CurveBatch::knots`]; the curve owns
    /// `point_count + degree + 1` knots from there.
    pub knot_offset: u32,
    /// Degree `k`.
    pub degree: u32,
    /// Ambient dimension: 3 (`S^2`) or 4 (`S^3`).
    pub dim: u32,
    /// Output index of the curve's first evenly spaced sample.
    pub even_offset: u32,
    /// Number of evenly spaced samples.
    pub even_count: u32,
    /// 0 in a batch (both engines ignore it there). In the GPU engine's
    /// copy: 0, or 1 + the index of the first of this curve's evenly spaced
    /// parameters in the uploaded pair table, for a curve whose `f64`
    /// parameters the kernel cannot reproduce from the sample index
    /// (`sphspline::gpu::PreparedCurves`).
    pub even_table: u32,
}

/// One explicit sample request. WGSL twin: `SamplePair` in `shaders/layout.wgsl`
/// (where `t` arrives as `f32`, converted on upload).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SamplePair {
    /// Index of the curve in the batch.
    pub curve: u32,
    /// Curve parameter, inside the curve's domain.
    pub t: f64,
}

/// One point set of an [`AverageBatch`]. WGSL twin: `AverageDesc` in
/// `shaders/layout.wgsl`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Pod, Zeroable)]
pub struct AverageDesc {
    /// Index of the first point (and weight) in the batch arrays.
    pub point_offset: u32,
    /// Number of points.
    pub point_count: u32,
    /// Ambient dimension: 3 (`S^2`) or 4 (`S^3`).
    pub dim: u32,
    /// Padding to 16 bytes; always 0.
    pub _pad: u32,
}

/// How a sample's computation ended. The same codes are written by the GPU
/// kernels (`STATUS_*` in `shaders/layout.wgsl`).
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Status {
    /// Converged to the tolerance.
    Converged = 0,
    /// The iteration cap was reached first; the point is the last iterate.
    NotConverged = 1,
    /// The points of non-zero weight do not lie in an open hemisphere: no
    /// average exists. The point is all zeros.
    IllPosed = 2,
}

impl Status {
    /// The status for a raw code, `None` for codes no kernel writes (for
    /// example the poison value of an unwritten output).
    pub fn from_code(code: u32) -> Option<Status> {
        match code {
            0 => Some(Status::Converged),
            1 => Some(Status::NotConverged),
            2 => Some(Status::IllPosed),
            _ => None,
        }
    }

    /// Lower-case name for reports and files.
    pub fn name(self) -> &'static str {
        match self {
            Status::Converged => "converged",
            Status::NotConverged => "not_converged",
            Status::IllPosed => "ill_posed",
        }
    }
}

/// Many curves and the samples wanted of them. See the module docs.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct CurveBatch {
    /// One descriptor per curve.
    pub curves: Vec<CurveDesc>,
    /// Control points of all curves, unit vectors padded to 4 coordinates.
    pub points: Vec<[f64; 4]>,
    /// Knots of all curves.
    pub knots: Vec<f64>,
    /// Explicit samples, after all evenly spaced ones.
    pub pairs: Vec<SamplePair>,
    even_total: u32,
}

/// The largest index any array of a batch may reach (kernels index with `u32`).
use crate::limits::MAX_SAMPLES as MAX_INDEX;

fn too_large(what: &str) -> Error {
    Error::InvalidParameter(format!(
        "batch too large: {what} exceeds {MAX_INDEX} entries"
    ))
}

impl CurveBatch {
    /// An empty batch.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds a curve with `even_count` evenly spaced samples and returns its
    /// index. `control_points` have 3 or 4 coordinates (normalised here);
    /// `knots` default to clamped uniform.
    ///
    /// Every curve must be added before any explicit pair, because evenly
    /// spaced samples come first in the output.
    pub fn push_curve<P: AsRef<[f64]>>(
        &mut self,
        control_points: &[P],
        degree: usize,
        knots: Option<Vec<f64>>,
        even_count: usize,
    ) -> Result<u32> {
        if !self.pairs.is_empty() {
            return Err(Error::InvalidParameter(
                "curves must be added before explicit (curve, t) samples".into(),
            ));
        }
        let curve = self.curves.len();
        let at = |e: Error| e.at(Location::Curve { index: curve });
        let Some(first) = control_points.first() else {
            return Err(at(Error::Empty));
        };
        let dim = first.as_ref().len();
        if dim != 3 && dim != 4 {
            return Err(at(Error::InvalidParameter(format!(
                "batches hold curves on S^2 or S^3 (3 or 4 coordinates), got {dim}"
            ))));
        }
        let kv = match knots {
            Some(k) => KnotVector::new(k, degree, control_points.len()),
            None => KnotVector::clamped_uniform(control_points.len(), degree),
        }
        .map_err(at)?;
        let mut flat = Vec::with_capacity(dim * control_points.len());
        for (i, p) in control_points.iter().enumerate() {
            prepare_point(p.as_ref(), dim, i, &mut flat).map_err(at)?;
        }
        let even_total = self.even_total as usize + even_count;
        if even_total > MAX_INDEX || self.points.len() + control_points.len() > MAX_INDEX {
            return Err(too_large("the sample or point count"));
        }
        self.curves.push(CurveDesc {
            point_offset: self.points.len() as u32,
            point_count: control_points.len() as u32,
            knot_offset: self.knots.len() as u32,
            degree: degree as u32,
            dim: dim as u32,
            even_offset: self.even_total,
            even_count: even_count as u32,
            even_table: 0,
        });
        self.points.extend(flat.chunks_exact(dim).map(|p| {
            let mut q = [0.0; 4];
            q[..dim].copy_from_slice(p);
            q
        }));
        self.knots.extend_from_slice(kv.knots());
        self.even_total = even_total as u32;
        Ok(curve as u32)
    }

    /// Adds an explicit sample of curve `curve` at parameter `t`.
    pub fn push_sample(&mut self, curve: u32, t: f64) -> Result<()> {
        let desc = self.curves.get(curve as usize).ok_or_else(|| {
            Error::InvalidParameter(format!(
                "sample {}: curve {curve} does not exist ({} curves)",
                self.pairs.len(),
                self.curves.len()
            ))
        })?;
        let (lo, hi) = self.domain(desc);
        // Rounding outside an end is the end (see `clamp_to_domain`).
        let t = crate::bspline::clamp_to_domain(t, lo, hi).map_err(|e| {
            e.at(Location::BatchSample {
                index: self.pairs.len(),
                curve: curve as usize,
            })
        })?;
        if self.len() >= MAX_INDEX {
            return Err(too_large("the sample count"));
        }
        self.pairs.push(SamplePair { curve, t });
        Ok(())
    }

    /// The domain `[u_k, u_(n+1)]` of a curve of this batch.
    pub fn domain(&self, desc: &CurveDesc) -> (f64, f64) {
        let k = &self.knots[desc.knot_offset as usize..];
        (k[desc.degree as usize], k[desc.point_count as usize])
    }

    /// The knots of a curve of this batch.
    pub fn curve_knots(&self, desc: &CurveDesc) -> &[f64] {
        let start = desc.knot_offset as usize;
        &self.knots[start..start + (desc.point_count + desc.degree + 1) as usize]
    }

    /// Number of evenly spaced samples (the first region of the output).
    pub fn even_len(&self) -> usize {
        self.even_total as usize
    }

    /// Total number of samples (both regions).
    pub fn len(&self) -> usize {
        self.even_total as usize + self.pairs.len()
    }

    /// Whether the batch asks for no samples.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Curve index and parameter of output sample `i`: the rule both engines
    /// follow (the GPU kernel computes the same in `f32`).
    pub fn sample(&self, i: usize) -> (u32, f64) {
        if i >= self.even_total as usize {
            let p = self.pairs[i - self.even_total as usize];
            return (p.curve, p.t);
        }
        // Last curve whose first sample is at or before i; curves with no
        // evenly spaced samples share their offset with the next curve and
        // are skipped by taking the last match.
        let c = self.curves.partition_point(|d| d.even_offset as usize <= i) - 1;
        let desc = &self.curves[c];
        (
            c as u32,
            even_param(
                self.domain(desc),
                i - desc.even_offset as usize,
                desc.even_count,
            ),
        )
    }
}

/// [`CurveBatch::sample`] for consecutive sample indices: the evenly spaced
/// samples of the curve found last are computed from its range directly,
/// without the binary search over the curves (the same `(curve, t)`). For
/// every pass over a batch's samples in order: the engines' sweeps, and
/// the bookkeeping of their output.
#[derive(Debug, Default, Clone)]
pub(crate) struct SampleCursor {
    /// The curve, its first and one-past-last even sample, its domain.
    current: Option<(u32, usize, usize, (f64, f64))>,
}

impl SampleCursor {
    /// `batch.sample(i)`, exactly.
    #[inline]
    pub(crate) fn sample(&mut self, batch: &CurveBatch, i: usize) -> (u32, f64) {
        if let Some((c, lo, hi, domain)) = self.current {
            if (lo..hi).contains(&i) {
                let count = batch.curves[c as usize].even_count;
                return (c, even_param(domain, i - lo, count));
            }
        }
        let (c, t) = batch.sample(i);
        self.current = (i < batch.even_len()).then(|| {
            let desc = &batch.curves[c as usize];
            let lo = desc.even_offset as usize;
            (c, lo, lo + desc.even_count as usize, batch.domain(desc))
        });
        (c, t)
    }
}

/// Many independent weighted averages. See the module docs.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct AverageBatch {
    /// One descriptor per point set.
    pub sets: Vec<AverageDesc>,
    /// Points of all sets, unit vectors padded to 4 coordinates.
    pub points: Vec<[f64; 4]>,
    /// Weights of all points, normalised to sum 1 within each set.
    pub weights: Vec<f64>,
}

impl AverageBatch {
    /// An empty batch.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds a point set (3 or 4 coordinates per point) with its weights;
    /// returns its index. Points and weights are checked and normalised as
    /// for [`crate::weighted_average`].
    pub fn push<P: AsRef<[f64]>>(&mut self, points: &[P], weights: &[f64]) -> Result<u32> {
        let set = self.sets.len();
        let at = |e: Error| e.at(Location::Average { index: set });
        let Some(first) = points.first() else {
            return Err(at(Error::Empty));
        };
        if points.len() != weights.len() {
            return Err(at(Error::LengthMismatch {
                points: points.len(),
                weights: weights.len(),
            }));
        }
        let dim = first.as_ref().len();
        if dim != 3 && dim != 4 {
            return Err(at(Error::InvalidParameter(format!(
                "batches hold points on S^2 or S^3 (3 or 4 coordinates), got {dim}"
            ))));
        }
        let mut flat = Vec::with_capacity(dim * points.len());
        for (i, p) in points.iter().enumerate() {
            prepare_point(p.as_ref(), dim, i, &mut flat).map_err(at)?;
        }
        let w = prepare_weights(weights).map_err(at)?;
        if self.points.len() + points.len() > MAX_INDEX {
            return Err(too_large("the point count"));
        }
        self.sets.push(AverageDesc {
            point_offset: self.points.len() as u32,
            point_count: points.len() as u32,
            dim: dim as u32,
            _pad: 0,
        });
        self.points.extend(flat.chunks_exact(dim).map(|p| {
            let mut q = [0.0; 4];
            q[..dim].copy_from_slice(p);
            q
        }));
        self.weights.extend(w);
        Ok(set as u32)
    }

    /// Number of averages.
    pub fn len(&self) -> usize {
        self.sets.len()
    }

    /// Whether the batch is empty.
    pub fn is_empty(&self) -> bool {
        self.sets.is_empty()
    }
}

impl AverageBatch {
    /// Why average `k` of `out` (the output of
    /// [`Engine::evaluate_averages`](crate::Engine::evaluate_averages) on this batch, iterated as `it`) has no
    /// result, located at
    /// [`Location::Average`] `k`; `None` where it converged.
    /// [`Error::NoConvergence`] with its iterations and residual, or for a
    /// set without an average the CPU's own reason ([`Error::IllPosed`] with
    /// the distance to the hemisphere).
    pub fn error(&self, out: &BatchOutput, k: usize, it: &Iteration) -> Option<Error> {
        let batch = self;
        let e = match out.status().get(k)? {
            Status::Converged => return None,
            Status::NotConverged => Error::NoConvergence {
                iterations: out.iterations()[k] as usize,
                residual: out.residuals().map_or(f64::NAN, |r| r[k]),
            },
            // The CPU says exactly why, with the distance to the hull.
            _ => {
                let desc = &batch.sets[k];
                let range =
                    desc.point_offset as usize..(desc.point_offset + desc.point_count) as usize;
                let dim = desc.dim as usize;
                let pts: Vec<&[f64]> = batch.points[range.clone()]
                    .iter()
                    .map(|p| &p[..dim])
                    .collect();
                weighted_average(&pts, &batch.weights[range], it)
                    .err()
                    .map(|e| e.root().clone())
                    .unwrap_or(Error::IllPosed { margin: 0.0 })
            }
        };
        Some(e.at(Location::Average { index: k }))
    }
}

/// The results of a batch, in output order, from either engine (GPU results
/// widened to `f64`), so that the two compare sample by sample.
///
/// Read the points with [`BatchOutput::point`] (the item's own `dim`
/// coordinates) or [`BatchOutput::coords`] (all rows, contiguous); then
/// [`BatchOutput::check`] turns the first item that did not converge into a
/// located error.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct BatchOutput {
    /// The points, padded to 4 coordinates (`w = 0` on `S^2`); all zeros for
    /// ill-posed samples.
    pub points: Vec<[f64; 4]>,
    /// The status of each sample.
    pub status: Vec<Status>,
    /// Iterations each sample took.
    pub iterations: Vec<u32>,
    /// Indices (in increasing order) of the samples a GPU run decided on
    /// the CPU: those its kernel left undecided (the cheap hemisphere test
    /// was inconclusive) or returned non-finite. Empty for CPU runs, where
    /// nothing is handed over. Comparisons of the GPU with the CPU leave
    /// these out (they would compare the CPU with itself).
    pub cpu_decided: Vec<usize>,
    /// Coordinates per item (3 or 4); empty means 4 for every item.
    pub(crate) dims: Vec<u8>,
    /// `|sum_i w_i log_q(p_i)|` at each average (radians, in `f64`); empty
    /// for curve batches.
    pub(crate) residuals: Vec<f64>,
    pub(crate) backend: UsedBackend,
    /// Why work meant for the GPU ran on the CPU, if it did.
    pub(crate) handoff: Option<String>,
    /// The first item that failed, as a located error.
    pub(crate) failure: Option<Error>,
}

impl BatchOutput {
    /// An output of `len` samples, all zero and ill-posed, to be filled in.
    pub fn with_len(len: usize) -> Self {
        BatchOutput {
            points: vec![[0.0; 4]; len],
            status: vec![Status::IllPosed; len],
            iterations: vec![0; len],
            ..BatchOutput::default()
        }
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// Whether there are no samples.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// Coordinates of item `i` (3 on `S^2`, 4 on `S^3`).
    pub fn dim(&self, i: usize) -> usize {
        self.dims.get(i).map_or(4, |&d| d as usize)
    }

    /// Item `i`: its `dim` coordinates, no padding. All zeros for an
    /// ill-posed item.
    ///
    /// # Panics
    /// If `i >= self.len()`.
    pub fn point(&self, i: usize) -> &[f64] {
        &self.points[i][..self.dim(i)]
    }

    /// All points, row after row, each row its item's `dim` coordinates (an
    /// `m x dim` array when every item has the same dimension).
    pub fn coords(&self) -> Vec<f64> {
        let mut out = Vec::with_capacity(self.len() * 4);
        for i in 0..self.len() {
            out.extend_from_slice(self.point(i));
        }
        out
    }

    /// The status of each item.
    pub fn status(&self) -> &[Status] {
        &self.status
    }

    /// The iterations each item took.
    pub fn iterations(&self) -> &[u32] {
        &self.iterations
    }

    /// For averages, `|sum_i w_i log_q(p_i)|` at each returned point
    /// (radians, computed in `f64` whichever engine found the point); `None`
    /// for curve samples.
    pub fn residuals(&self) -> Option<&[f64]> {
        (!self.residuals.is_empty()).then_some(&self.residuals[..])
    }

    /// The engine that computed these results.
    pub fn backend(&self) -> UsedBackend {
        self.backend
    }

    /// Why [`Backend::Auto`](crate::Backend::Auto) computed on the CPU work
    /// large enough for the GPU (knots or parameters beyond the `f32` range
    /// or resolution: "curve 3, knot 5: 1e39 is beyond the f32 range ...",
    /// a batch beyond the GPU's limits, `f64` precision without
    /// `SHADER_F64`); `None` if it did not.
    pub fn handoff(&self) -> Option<&str> {
        self.handoff.as_deref()
    }

    /// `Ok` when every item converged; else the first failure as an error
    /// located at its average (`average i`) or its curve and sample
    /// (`curve c, sample k (t = ..)`, `k` counted within the curve):
    /// [`Error::NoConvergence`] or [`Error::IllPosed`].
    ///
    /// ```
    /// use sphspline::{Backend, Engine, Error, Iteration, Location};
    /// use sphspline::batch::AverageBatch;
    /// // Set 1 is two antipodal points: no average exists.
    /// let points = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 1.0, 0.0, 0.0, -1.0, 0.0, 0.0];
    /// let batch = AverageBatch::from_arrays(&points, None, 2, 2, 3).unwrap();
    /// let engine = Engine::new(Backend::Cpu).unwrap();
    /// let out = engine.evaluate_averages(&batch, &Iteration::default()).unwrap();
    /// let e = out.check().unwrap_err();
    /// assert_eq!(e.locations(), [&Location::Average { index: 1 }]);
    /// assert!(matches!(e.root(), Error::IllPosed { .. }));
    /// ```
    pub fn check(&self) -> Result<()> {
        match &self.failure {
            Some(e) => Err(e.clone()),
            None => match self.status.iter().position(|&s| s != Status::Converged) {
                // An output not made by an `Engine`: no location to give.
                Some(i) => Err(match self.status[i] {
                    Status::NotConverged => Error::NoConvergence {
                        iterations: self.iterations[i] as usize,
                        residual: f64::NAN,
                    },
                    _ => Error::IllPosed { margin: 0.0 },
                }
                .at(Location::Other(format!("item {i}")))),
                None => Ok(()),
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn quarter(n: usize) -> Vec<[f64; 3]> {
        (0..n)
            .map(|i| {
                let a = i as f64 * 0.2;
                [a.cos(), a.sin(), 0.0]
            })
            .collect()
    }

    #[test]
    fn batch_sample_maps_index_to_curve_and_param() {
        let mut b = CurveBatch::new();
        b.push_curve(&quarter(4), 3, None, 3).unwrap();
        b.push_curve(&quarter(5), 2, None, 0).unwrap();
        b.push_curve(
            &quarter(6),
            3,
            Some(vec![0., 0., 0., 0., 1., 2., 3., 3., 3., 3.]),
            4,
        )
        .unwrap();
        b.push_sample(1, 0.25).unwrap();
        assert_eq!(b.len(), 8);
        assert_eq!(b.sample(0), (0, 0.0));
        assert_eq!(b.sample(1), (0, 0.5));
        assert_eq!(b.sample(2), (0, 1.0));
        assert_eq!(b.sample(3), (2, 0.0));
        assert_eq!(b.sample(4), (2, 1.0));
        assert_eq!(b.sample(6), (2, 3.0));
        assert_eq!(b.sample(7), (1, 0.25));
        assert_eq!(b.curve_knots(&b.curves[1]).len(), 8);
    }

    #[test]
    fn batch_rejects_bad_curves_with_location() {
        let mut b = CurveBatch::new();
        let e = b
            .push_curve(&[[1.0, 0.0], [0.0, 1.0]], 1, None, 2)
            .unwrap_err();
        assert!(e.to_string().starts_with("curve 0"), "{e}");
        let e = b
            .push_curve(&[[1.0, 0.0, 0.0], [0.0, f64::NAN, 0.0]], 1, None, 2)
            .unwrap_err();
        assert_eq!(e.root(), &Error::NonFinitePoint { index: 1 });
        b.push_curve(&quarter(3), 2, None, 2).unwrap();
        assert!(matches!(
            b.push_sample(0, 2.0).unwrap_err().root(),
            Error::OutOfDomain { .. }
        ));
        assert!(b.push_sample(5, 0.5).is_err());
        b.push_sample(0, 0.5).unwrap();
        assert!(b.push_curve(&quarter(3), 2, None, 2).is_err());
    }

    proptest::proptest! {
        /// The cursor gives `sample(i)` bit for bit, whatever the order of
        /// the indices: in order, backwards, and jumping around, over
        /// curves with 0, 1 or many even samples and explicit pairs.
        #[test]
        fn sample_cursor_is_sample(
            evens in proptest::collection::vec(0usize..6, 1..8),
            pairs in proptest::collection::vec((0usize..8, 0.0f64..1.0), 0..6),
            jumps in proptest::collection::vec(0usize..64, 0..40),
        ) {
            let mut b = CurveBatch::new();
            for (c, &even) in evens.iter().enumerate() {
                b.push_curve(&quarter(4 + c % 3), 1 + c % 3, None, even).unwrap();
            }
            for &(c, t) in &pairs {
                b.push_sample((c % evens.len()) as u32, t).unwrap();
            }
            let all = b.len();
            let mut orders: Vec<Vec<usize>> = vec![(0..all).collect(), (0..all).rev().collect()];
            orders.push(jumps.iter().filter_map(|&j| (all > 0).then_some(j % all.max(1))).collect());
            for order in orders {
                let mut cursor = SampleCursor::default();
                for i in order {
                    let (c, t) = cursor.sample(&b, i);
                    let (c0, t0) = b.sample(i);
                    proptest::prop_assert_eq!(c, c0);
                    proptest::prop_assert_eq!(t.to_bits(), t0.to_bits(), "sample {}", i);
                }
            }
        }
    }
}
