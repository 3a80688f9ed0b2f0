//! The sizes a caller may ask for, checked before anything is allocated:
//! the one home of the limit on samples (the batch engine indexes with
//! `u32`) and of the check that a call's results fit in memory, used by the
//! batches, the command and the Python package alike.

use crate::error::{Error, Result};

/// The most samples one call may ask for, and the largest index any array
/// of a batch may reach: the batch engine (CPU and GPU alike) indexes
/// samples, points and knots with `u32`, and `u32::MAX` marks "none".
/// [`crate::SphereBSpline::even_params`] spaces its parameters by the same
/// `u32` count.
pub const MAX_SAMPLES: usize = u32::MAX as usize - 1;

/// Checks a request for `count` samples (`what` names it in the message,
/// e.g. `samples` or `t`) whose results hold `bytes_each` bytes a sample
/// at their peak: [`Error::TooLarge`] when `count` is more than
/// [`MAX_SAMPLES`], or when the `count * bytes_each` bytes cannot be
/// allocated now (tried once and given back at once, so a memory limit
/// such as `ulimit -v` gives this error rather than an abort half way
/// through). Nothing is kept: the caller then allocates as usual.
///
/// ```
/// use sphspline::{check_samples, Error, MAX_SAMPLES};
/// assert!(check_samples("samples", 1000, 24).is_ok());
/// let e = check_samples("samples", MAX_SAMPLES + 1, 24).unwrap_err();
/// assert!(matches!(e, Error::TooLarge(_)) && e.to_string().contains("per call"));
/// ```
pub fn check_samples(what: &str, count: usize, bytes_each: usize) -> Result<()> {
    if count > MAX_SAMPLES {
        return Err(Error::TooLarge(format!(
            "{what}: {count} samples is more than the limit of {MAX_SAMPLES} samples per call"
        )));
    }
    check_room(what, count, bytes_each, "samples")
}

/// Checks that `count` items of `bytes_each` bytes (`unit` names the
/// items) can be allocated now: [`Error::TooLarge`] when their size
/// overflows the address space or the allocator refuses it. The block is
/// reserved (not touched, so it costs no physical memory) and given back
/// at once.
///
/// ```
/// use sphspline::{check_room, Error};
/// assert!(check_room("points", 1 << 20, 8, "points").is_ok());
/// // A size that overflows the address space is refused before any allocation.
/// let e = check_room("points", usize::MAX / 2, 8, "points").unwrap_err();
/// assert!(matches!(e, Error::TooLarge(_)) && e.to_string().starts_with("too large: points: "));
/// ```
pub fn check_room(what: &str, count: usize, bytes_each: usize, unit: &str) -> Result<()> {
    let refused = |bytes: String| {
        Error::TooLarge(format!(
            "{what}: {count} {unit} need {bytes} bytes, more than this process can allocate"
        ))
    };
    let bytes = count
        .checked_mul(bytes_each)
        .filter(|&b| b <= isize::MAX as usize)
        .ok_or_else(|| refused(format!("{} * {bytes_each}", count)))?;
    let mut probe: Vec<u8> = Vec::new();
    probe
        .try_reserve_exact(bytes)
        .map_err(|_| refused(bytes.to_string()))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_beyond_the_limit_are_refused_before_any_allocation() {
        let e = check_samples("samples", MAX_SAMPLES + 1, 1).unwrap_err();
        assert!(matches!(e, Error::TooLarge(_)), "{e}");
        assert_eq!(
            e.to_string(),
            format!(
                "too large: samples: {} samples is more than the limit of {MAX_SAMPLES} samples \
                 per call",
                MAX_SAMPLES + 1
            )
        );
        assert!(check_samples("t", 1000, 64).is_ok());
        assert!(check_samples("t", MAX_SAMPLES, 0).is_ok());
    }

    #[test]
    fn sizes_beyond_the_address_space_are_refused() {
        let e = check_room("t", usize::MAX / 2, 3, "samples").unwrap_err();
        assert!(
            e.to_string()
                .contains("more than this process can allocate"),
            "{e}"
        );
        // isize::MAX bytes (8 EiB on 64-bit) no allocator gives.
        let e = check_room("t", isize::MAX as usize, 1, "samples").unwrap_err();
        assert!(matches!(e, Error::TooLarge(_)), "{e}");
    }
}
