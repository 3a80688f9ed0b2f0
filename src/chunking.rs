//! Splitting GPU work against a device's limits: pure functions, no device.
//!
//! A batch's inputs (curves, control points, knots, pairs; or point sets,
//! points, weights) are uploaded once and must each fit in one storage
//! binding ([`check_input`]). Its output is produced in *chunks* of
//! consecutive samples ([`plan_chunks`]): each chunk fits one output binding
//! and one dispatch, and is read back before the next one runs, so memory
//! stays bounded however large the batch.
//!
//! A dispatch runs `dispatch_x * dispatch_y` workgroups of `workgroup_size`
//! invocations; invocation `(x, y)` (global ids) handles local sample
//! `x + y * row_width` with `row_width = dispatch_x * workgroup_size`, and
//! invocations past the chunk's count do nothing. One row is used while
//! `max_workgroups_per_dimension` workgroups suffice (65535 on most devices,
//! about 4 million samples at 64 per group); beyond that the chunk takes
//! several rows.

use crate::error::{Error, Result};

/// Default cap on the samples of one chunk, whatever the device allows:
/// `2^20` samples (24 MiB of output and as much staging), so that memory stays
/// modest and a single dispatch stays short (desktop drivers reset GPUs whose
/// dispatches run for seconds).
pub const DEFAULT_MAX_CHUNK_SAMPLES: u64 = 1 << 20;

/// The limits a chunk plan must respect.
///
/// [`ChunkLimits::from_device`] derives them from a device; tests lower them
/// to force many chunks, several dispatch rows or a too-large input.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ChunkLimits {
    /// Most samples in one chunk (bounded by the output binding size).
    pub max_chunk_samples: u64,
    /// Most workgroups along one dispatch dimension
    /// (`max_compute_workgroups_per_dimension`).
    pub max_workgroups_per_dimension: u32,
    /// Invocations per workgroup (the kernels' `WORKGROUP_SIZE`).
    pub workgroup_size: u32,
    /// Most bytes of one input array (one storage binding, one buffer).
    pub max_input_bytes: u64,
}

impl ChunkLimits {
    /// Limits for a device: output chunks of at most
    /// [`DEFAULT_MAX_CHUNK_SAMPLES`] samples of `sample_bytes` each, and no
    /// more than one storage binding or one buffer holds; inputs up to the
    /// smaller of the binding and buffer limits.
    pub fn from_device(
        max_storage_buffer_binding_size: u64,
        max_buffer_size: u64,
        max_compute_workgroups_per_dimension: u32,
        workgroup_size: u32,
        sample_bytes: u64,
    ) -> ChunkLimits {
        let max_bytes = max_storage_buffer_binding_size.min(max_buffer_size);
        ChunkLimits {
            max_chunk_samples: (max_bytes / sample_bytes.max(1)).min(DEFAULT_MAX_CHUNK_SAMPLES),
            max_workgroups_per_dimension: max_compute_workgroups_per_dimension,
            workgroup_size,
            max_input_bytes: max_bytes,
        }
    }

    /// The samples one chunk may really hold: [`ChunkLimits::max_chunk_samples`],
    /// and no more than a full square of workgroups can cover.
    pub fn samples_per_chunk(&self) -> u64 {
        let groups = self.max_workgroups_per_dimension as u64;
        self.max_chunk_samples
            .min(groups * groups * self.workgroup_size as u64)
    }

    fn check(&self) -> Result<()> {
        if self.max_chunk_samples == 0
            || self.max_workgroups_per_dimension == 0
            || self.workgroup_size == 0
        {
            return Err(Error::InvalidParameter(format!(
                "chunk limits must all be positive, got {self:?}"
            )));
        }
        Ok(())
    }
}

/// One chunk of output samples and its dispatch.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Chunk {
    /// Output index of the chunk's first sample.
    pub first: usize,
    /// Number of samples.
    pub count: usize,
    /// Workgroups along x.
    pub dispatch_x: u32,
    /// Workgroups along y (rows); 1 unless one row is not enough.
    pub dispatch_y: u32,
}

impl Chunk {
    /// Invocations per dispatch row, `dispatch_x * workgroup_size`: local
    /// sample index of invocation `(x, y)` is `x + y * row_width`.
    pub fn row_width(&self, workgroup_size: u32) -> u32 {
        self.dispatch_x * workgroup_size
    }
}

/// Splits `samples` outputs into chunks that respect `limits`, in order,
/// covering `0..samples` exactly once (an empty plan for no samples).
///
/// Each chunk holds [`ChunkLimits::samples_per_chunk`] samples (the last one
/// the rest). Its `ceil(count / workgroup_size)` workgroups take one row when
/// they fit the per-dimension limit, otherwise the fewest rows that do, with
/// the row length balanced so that at most one partial row is wasted.
///
/// # Errors
/// [`Error::InvalidParameter`] when a limit is zero.
pub fn plan_chunks(samples: usize, limits: &ChunkLimits) -> Result<Vec<Chunk>> {
    limits.check()?;
    let per_chunk = limits.samples_per_chunk() as usize;
    let wg = limits.workgroup_size as u64;
    let max_dim = limits.max_workgroups_per_dimension as u64;
    let mut chunks = Vec::with_capacity(samples.div_ceil(per_chunk.max(1)));
    let mut first = 0;
    while first < samples {
        let count = per_chunk.min(samples - first);
        let groups = (count as u64).div_ceil(wg);
        let rows = groups.div_ceil(max_dim);
        let per_row = groups.div_ceil(rows);
        chunks.push(Chunk {
            first,
            count,
            dispatch_x: per_row as u32,
            dispatch_y: rows as u32,
        });
        first += count;
    }
    Ok(chunks)
}

/// Checks that input array `name` of `bytes` bytes fits one storage binding.
///
/// # Errors
/// [`Error::BatchTooLarge`] naming the array, its size and the limit.
pub fn check_input(name: &str, bytes: u64, limits: &ChunkLimits) -> Result<()> {
    if bytes > limits.max_input_bytes {
        return Err(Error::BatchTooLarge(format!(
            "the {name} array needs {bytes} bytes, more than the device's limit of {} bytes \
             for one storage buffer binding; split the batch",
            limits.max_input_bytes
        )));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn limits(max_chunk: u64, max_dim: u32, wg: u32) -> ChunkLimits {
        ChunkLimits {
            max_chunk_samples: max_chunk,
            max_workgroups_per_dimension: max_dim,
            workgroup_size: wg,
            max_input_bytes: 1000,
        }
    }

    /// Every property a plan must have.
    fn check_plan(samples: usize, l: &ChunkLimits) -> Vec<Chunk> {
        let plan = plan_chunks(samples, l).unwrap();
        let mut next = 0;
        for c in &plan {
            assert_eq!(
                c.first, next,
                "chunks must tile the output in order: {plan:?}"
            );
            assert!(c.count > 0 && c.count as u64 <= l.samples_per_chunk());
            assert!(c.dispatch_x >= 1 && c.dispatch_x <= l.max_workgroups_per_dimension);
            assert!(c.dispatch_y >= 1 && c.dispatch_y <= l.max_workgroups_per_dimension);
            let row = c.row_width(l.workgroup_size) as u64;
            let covered = row * c.dispatch_y as u64;
            assert!(
                covered >= c.count as u64,
                "dispatch must cover the chunk: {c:?}"
            );
            // No wasted rows: the last row holds at least one sample.
            assert!(row * (c.dispatch_y as u64 - 1) < c.count as u64, "{c:?}");
            next += c.count;
        }
        assert_eq!(next, samples, "chunks must cover every sample exactly once");
        plan
    }

    #[test]
    fn plan_chunks_covers_exactly_once() {
        for samples in [0, 1, 63, 64, 65, 1000, 4097, 100_000] {
            for l in [
                limits(1 << 20, 65535, 64),
                limits(100, 65535, 64),
                limits(7, 3, 2),
                limits(1, 1, 1),
            ] {
                check_plan(samples, &l);
            }
        }
        assert!(plan_chunks(0, &limits(10, 10, 64)).unwrap().is_empty());
    }

    #[test]
    fn plan_chunks_uses_one_row_while_it_fits() {
        let plan = check_plan(1000, &limits(1 << 20, 65535, 64));
        assert_eq!(
            plan,
            vec![Chunk {
                first: 0,
                count: 1000,
                dispatch_x: 16,
                dispatch_y: 1
            }]
        );
    }

    #[test]
    fn plan_chunks_goes_2d_past_the_dimension_limit() {
        // 1000 samples, 8 per group: 125 groups, at most 20 per row: 7 rows,
        // balanced to 18 groups each (the last row partly used).
        let plan = check_plan(1000, &limits(1 << 20, 20, 8));
        assert_eq!(plan.len(), 1);
        assert_eq!((plan[0].dispatch_x, plan[0].dispatch_y), (18, 7));
        // Balanced rows: 11 groups need 2 rows of 6, not 10 + 1.
        let plan = check_plan(88, &limits(1 << 20, 10, 8));
        assert_eq!((plan[0].dispatch_x, plan[0].dispatch_y), (6, 2));
    }

    #[test]
    fn plan_chunks_respects_the_chunk_size_and_square_limit() {
        let plan = check_plan(1000, &limits(300, 65535, 64));
        assert_eq!(
            plan.iter().map(|c| c.count).collect::<Vec<_>>(),
            vec![300, 300, 300, 100]
        );
        // A 3 x 3 grid of 2-invocation groups covers 18 samples at most.
        let l = limits(1 << 20, 3, 2);
        assert_eq!(l.samples_per_chunk(), 18);
        let plan = check_plan(40, &l);
        assert_eq!(plan.len(), 3);
        assert_eq!((plan[0].dispatch_x, plan[0].dispatch_y), (3, 3));
    }

    #[test]
    fn plan_chunks_rejects_zero_limits() {
        for l in [limits(0, 10, 64), limits(10, 0, 64), limits(10, 10, 0)] {
            assert!(matches!(
                plan_chunks(5, &l),
                Err(Error::InvalidParameter(_))
            ));
        }
    }

    #[test]
    fn chunk_limits_from_device_takes_the_smaller_buffer_limit() {
        let l = ChunkLimits::from_device(1 << 27, 1 << 28, 65535, 64, 24);
        assert_eq!(l.max_input_bytes, 1 << 27);
        assert_eq!(l.max_chunk_samples, DEFAULT_MAX_CHUNK_SAMPLES);
        let l = ChunkLimits::from_device(1 << 30, 2400, 65535, 64, 24);
        assert_eq!(l.max_chunk_samples, 100);
        assert_eq!(l.max_input_bytes, 2400);
    }

    #[test]
    fn check_input_names_array_size_and_limit() {
        let l = limits(10, 10, 64);
        assert!(check_input("knots", 1000, &l).is_ok());
        let e = check_input("knots", 1001, &l).unwrap_err();
        assert!(matches!(e, Error::BatchTooLarge(_)));
        let msg = e.to_string();
        assert!(
            msg.contains("knots") && msg.contains("1001") && msg.contains("1000"),
            "{msg}"
        );
    }
}
