//! How one average (or one curve sample) is iterated: [`Iteration`], the
//! one knob type of every numerical call, checked once.
//!
//! The CPU computes in `f64` to [`Iteration::tolerance`]; the GPU computes
//! in `f32` and stops at `max(tolerance, 1e-7)` (it is asked no more than
//! `f32` gives), or, with [`Precision::F64`], polishes its answers in `f64`
//! to the CPU's tolerance.

use std::fmt;
use std::str::FromStr;

use crate::error::{Error, Result};

/// The iteration used to find the average.
///
/// ```
/// use sphspline::{weighted_average, Algorithm, Iteration};
/// let corners = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
/// let run = |algorithm| {
///     weighted_average(&corners, &[1.0, 2.0, 3.0], &Iteration { algorithm, ..Iteration::default() })
/// };
/// let (a1, a2) = (run(Algorithm::A1)?, run(Algorithm::A2)?);
/// // The same average; Newton (A2) needs fewer iterations than the fixed point.
/// assert!(a1.point.iter().zip(&a2.point).all(|(x, y)| (x - y).abs() < 1e-15));
/// assert!(a2.iterations < a1.iterations);
/// # Ok::<(), sphspline::Error>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Hash)]
pub enum Algorithm {
    /// Tangent-plane fixed point `q <- exp_q(sum w_i l_q(p_i))`: cheap
    /// iterations, linear convergence that slows as the points spread out.
    A1,
    /// Newton's method on `g(q) = 0`, safeguarded by A1 steps: quadratic
    /// convergence, a few iterations to full `f64` accuracy.
    #[default]
    A2,
}

impl Algorithm {
    /// Lower-case name, as used by the command line and in JSON (`"a1"`, `"a2"`).
    pub fn name(self) -> &'static str {
        match self {
            Algorithm::A1 => "a1",
            Algorithm::A2 => "a2",
        }
    }
}

/// Default tolerance on the residual `|sum_i w_i l_q(p_i)|` (radians).
///
/// Rounding alone makes the residual of the exact answer, computed in `f64`,
/// a few times `1e-16`; at `1e-15` A2 stops within a few ulps of the true
/// average.
pub const DEFAULT_TOLERANCE: f64 = 1e-15;

/// Default cap on iterations. A2 needs 3 to 5; A1 needs tens to hundreds for
/// widely spread points.
pub const DEFAULT_MAX_ITERATIONS: usize = 1000;

/// Residual tolerance and iteration cap of an average or curve sample, the
/// iteration that runs, and the GPU's arithmetic: the knobs of every call
/// that averages, whichever engine runs it.
///
/// ```
/// use sphspline::{Algorithm, Iteration};
/// let it = Iteration { algorithm: Algorithm::A1, ..Iteration::default() };
/// assert_eq!(it.tolerance, 1e-15);
/// assert!(it.check().is_ok());
/// assert!(Iteration { max_iterations: 0, ..it }.check().is_err());
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Iteration {
    /// Which iteration runs.
    pub algorithm: Algorithm,
    /// Stop when the residual `|sum_i w_i l_q(p_i)|` is at most this
    /// (radians, positive and finite); with [`Algorithm::A2`], the Newton
    /// step `|H^-1 g|` (the estimated distance to the average) must also be
    /// at most a quarter of this, unless the cap is reached with the residual
    /// below it. Because the exact residual is blurred by rounding, the
    /// iteration also stops when the residual stops falling at a level below
    /// 16 times this tolerance (it then counts as converged). The GPU stops
    /// its `f32` stage at `max(tolerance, 1e-7)`.
    pub tolerance: f64,
    /// Iteration cap (at least 1); an item that reaches it has not converged
    /// ([`Error::NoConvergence`]).
    pub max_iterations: usize,
    /// The GPU's arithmetic (default [`Precision::F32`]); the CPU always
    /// computes in `f64`.
    pub precision: Precision,
}

impl Default for Iteration {
    fn default() -> Self {
        Iteration {
            algorithm: Algorithm::A2,
            tolerance: DEFAULT_TOLERANCE,
            max_iterations: DEFAULT_MAX_ITERATIONS,
            precision: Precision::F32,
        }
    }
}

impl Iteration {
    /// The default iteration with `algorithm`.
    pub fn with_algorithm(algorithm: Algorithm) -> Self {
        Iteration {
            algorithm,
            ..Self::default()
        }
    }

    /// Checks the knobs: the one check of a tolerance and an iteration cap.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for a tolerance that is not a positive
    /// finite number, or an iteration cap of 0.
    pub fn check(&self) -> Result<()> {
        check_tolerance("tolerance", self.tolerance)?;
        if self.max_iterations == 0 {
            return Err(Error::InvalidParameter(
                "max_iterations must be at least 1".into(),
            ));
        }
        Ok(())
    }
}

/// Checks that the tolerance `name` is a positive finite number.
///
/// # Errors
/// [`Error::InvalidParameter`] naming it otherwise.
pub(crate) fn check_tolerance(name: &str, tolerance: f64) -> Result<()> {
    if tolerance.is_finite() && tolerance > 0.0 {
        Ok(())
    } else {
        Err(Error::InvalidParameter(format!(
            "{name} must be a positive finite number, got {tolerance}"
        )))
    }
}

impl FromStr for Algorithm {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s.trim().to_ascii_lowercase().as_str() {
            "a1" => Ok(Algorithm::A1),
            "a2" => Ok(Algorithm::A2),
            other => Err(Error::InvalidParameter(format!(
                "unknown algorithm {other:?}: expected \"a1\" or \"a2\""
            ))),
        }
    }
}

impl fmt::Display for Algorithm {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// The arithmetic of the GPU engine's answers.
///
/// The CPU engine always computes in `f64`. On the GPU, [`Precision::F32`]
/// (default) answers to about `2e-7` rad; [`Precision::F64`] converges in
/// `f32` as before and then polishes every answer with one or two `f64`
/// Newton steps (`shaders/polish.wgsl`, with the crate's own `f64` `atan2`,
/// `sin` and `cos`), to within `1e-15` rad of the CPU engine. `F64` needs an
/// adapter with `SHADER_F64`: without it [`Backend::Gpu`](crate::Backend::Gpu) is an error that
/// says so and [`Backend::Auto`](crate::Backend::Auto) uses the CPU.
///
/// ```
/// use sphspline::{AverageRequest, Backend, Engine, Iteration, Precision};
/// assert_eq!("F64".parse::<Precision>()?, Precision::F64);
/// // The CPU engine computes in f64 whatever the GPU is asked for.
/// let engine = Engine::new(Backend::Cpu)?;
/// let pts = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
/// let sets = [AverageRequest { points: &pts, dim: 3, weights: Some(&[1.0, 2.0, 3.0]) }];
/// let run = |precision| engine.evaluate_average_list(&sets, &Iteration { precision, ..Iteration::default() });
/// assert_eq!(run(Precision::F32)?.averages, run(Precision::F64)?.averages);
/// # Ok::<(), sphspline::Error>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Hash)]
pub enum Precision {
    /// `f32` kernels alone.
    #[default]
    F32,
    /// `f32` kernels, then an `f64` polish to the CPU's stopping rule.
    F64,
}

impl Precision {
    /// Lower-case name (`"f32"`, `"f64"`).
    pub fn name(self) -> &'static str {
        match self {
            Precision::F32 => "f32",
            Precision::F64 => "f64",
        }
    }
}

impl FromStr for Precision {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s.trim().to_ascii_lowercase().as_str() {
            "f32" => Ok(Precision::F32),
            "f64" => Ok(Precision::F64),
            other => Err(Error::InvalidParameter(format!(
                "unknown precision {other:?}: expected f32 or f64"
            ))),
        }
    }
}

impl fmt::Display for Precision {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}
