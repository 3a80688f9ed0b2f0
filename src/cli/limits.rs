//! The command's size limits, checked before anything is allocated (with
//! checked arithmetic, so that a figure near `u64::MAX` is reported as
//! given, never wrapped). Too large is an input error (exit 2) naming the
//! limit and the figure.

use super::error::{CliError, CliResult};

/// Most samples one run may ask for, over all curves: the library's
/// [`sphspline::MAX_SAMPLES`] (the batch engine indexes samples with `u32`).
pub const MAX_SAMPLES: u64 = sphspline::MAX_SAMPLES as u64;

/// Most random samples `demo --size` may ask for: the demo keeps its whole
/// batch of curves (about 3 bytes a sample) and, with a GPU, compares every
/// sample with the CPU (two results of about 40 bytes a sample), so this
/// bounds it to a few GiB. `bench` and the other commands take more.
pub const MAX_DEMO_SAMPLES: u64 = 100_000_000;

/// Highest curve degree accepted (a curve of degree `k` blends `k + 1`
/// control points at every sample, so its cost grows as `k^2`).
pub const MAX_DEGREE: u64 = 1 << 16;

/// `n` samples asked for by `what` (a flag, a field), checked against
/// [`MAX_SAMPLES`].
pub fn samples(what: &str, n: u64) -> CliResult<usize> {
    if n > MAX_SAMPLES {
        return Err(CliError::input(format!(
            "{what}: {n} samples is more than the limit of {MAX_SAMPLES} samples per run"
        )));
    }
    usize::try_from(n).map_err(|_| {
        CliError::input(format!(
            "{what}: {n} samples does not fit this machine's address space"
        ))
    })
}

/// The samples of `demo --size`, checked against [`MAX_DEMO_SAMPLES`].
pub fn demo_samples(n: u64) -> CliResult<usize> {
    if n > MAX_DEMO_SAMPLES {
        return Err(CliError::input(format!(
            "--size: {n} samples is more than the demo's limit of {MAX_DEMO_SAMPLES} samples \
             (for larger batches use sphspline eval, or sphspline bench)"
        )));
    }
    samples("--size", n)
}

/// Most control points a fitted curve may ask for (`fit --control-points`,
/// `"control_points"`): its knots and normal equations are built before
/// the data are compared with the count (with smoothing, more control
/// points than data are allowed), so the count alone must fit in memory.
pub const MAX_CONTROL_POINTS: u64 = 1 << 20;

/// A count of control points given by `what`, checked against
/// [`MAX_CONTROL_POINTS`].
pub fn control_points(what: &str, n: u64) -> CliResult<usize> {
    if n > MAX_CONTROL_POINTS {
        return Err(CliError::input(format!(
            "{what}: {n} control points is more than the limit of {MAX_CONTROL_POINTS} \
             control points per curve"
        )));
    }
    Ok(n as usize)
}

/// A degree given by `what`, checked against [`MAX_DEGREE`].
pub fn degree(what: &str, k: u64) -> CliResult<usize> {
    if k > MAX_DEGREE {
        return Err(CliError::input(format!(
            "{what}: degree {k} is more than the limit of degree {MAX_DEGREE}"
        )));
    }
    Ok(k as usize)
}

/// The sum of `counts`, checked against [`MAX_SAMPLES`] as it grows.
pub fn total_samples(counts: impl IntoIterator<Item = usize>) -> CliResult<usize> {
    let mut total: u64 = 0;
    for c in counts {
        total = total.saturating_add(c as u64);
        if total > MAX_SAMPLES {
            return Err(CliError::input(format!(
                "the curves ask for more than {MAX_SAMPLES} samples in all, the limit per run \
                 (split the input, or ask for fewer samples)"
            )));
        }
    }
    Ok(total as usize)
}
