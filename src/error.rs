//! The one error type of the crate.
//!
//! Every variant names what was wrong and where (an index into the caller's
//! input), so that a message can point at the offending point, weight, knot or
//! sample. Nothing in the crate panics on bad input, and no NaN is ever
//! returned in place of an error.

use thiserror::Error;

use crate::location::Location;

/// Everything that can go wrong in `sphspline`.
///
/// ```
/// use sphspline::{weighted_average, Error, Iteration, Location};
/// let pts = [[1.0, 0.0, 0.0], [f64::NAN, 0.0, 1.0]];
/// let e = weighted_average(&pts, &[1.0, 1.0], &Iteration::default()).unwrap_err();
/// // The error names the offending input by its index, as data and in words.
/// assert_eq!(e, Error::NonFinitePoint { index: 1 });
/// assert_eq!(e.to_string(), "point 1: not a finite number");
/// // A list's entry wraps it in where it is; `root` and `locations` unwrap.
/// let located = e.clone().at(Location::Curve { index: 3 });
/// assert_eq!(located.to_string(), "curve 3: point 1: not a finite number");
/// assert_eq!((located.root(), located.locations()), (&e, vec![&Location::Curve { index: 3 }]));
/// ```
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum Error {
    /// No points were given.
    #[error("no points were given")]
    Empty,

    /// The points and weights have different lengths.
    #[error("{points} points but {weights} weights: the lengths must match")]
    LengthMismatch {
        /// Number of points.
        points: usize,
        /// Number of weights.
        weights: usize,
    },

    /// A point has a different number of coordinates than the first one.
    #[error("point {index}: {found} coordinates, expected {expected}")]
    DimensionMismatch {
        /// Index of the offending point.
        index: usize,
        /// Coordinates of the first point (or the dimension required).
        expected: usize,
        /// Coordinates of this point.
        found: usize,
    },

    /// Points need at least two coordinates (`S^d` with `d >= 1`).
    #[error("points have {found} coordinates: at least 2 are needed (S^d with d >= 1)")]
    DimensionTooSmall {
        /// Coordinates of the points.
        found: usize,
    },

    /// A coordinate of a point is NaN or infinite.
    #[error("point {index}: not a finite number")]
    NonFinitePoint {
        /// Index of the offending point.
        index: usize,
    },

    /// A point is the zero vector (or too short to normalise).
    #[error("point {index}: zero-length vector, it has no direction on the sphere")]
    ZeroVector {
        /// Index of the offending point.
        index: usize,
    },

    /// A weight is NaN or infinite.
    #[error("weight {index}: not a finite number")]
    NonFiniteWeight {
        /// Index of the offending weight.
        index: usize,
    },

    /// A weight is negative.
    #[error("weight {index}: negative ({value}); weights must be >= 0")]
    NegativeWeight {
        /// Index of the offending weight.
        index: usize,
        /// Its value.
        value: f64,
    },

    /// All weights are zero.
    #[error("the weights sum to zero: at least one must be positive")]
    ZeroTotalWeight,

    /// The points of non-zero weight do not lie in an open hemisphere.
    #[error(
        "points do not lie in an open hemisphere, so the spherical average is not defined \
         (distance from the origin to their convex hull: {margin:e})"
    )]
    IllPosed {
        /// Distance from the origin to the convex hull of the points of
        /// non-zero weight: zero (up to rounding) when the hull holds the origin.
        margin: f64,
    },

    /// The iteration did not reach the tolerance within the cap.
    #[error("no convergence after {iterations} iterations (residual {residual:e})")]
    NoConvergence {
        /// Iterations taken.
        iterations: usize,
        /// Residual `|sum w_i l_q(p_i)|` (or, for interpolation, the largest
        /// angular miss in radians) when the cap was reached.
        residual: f64,
    },

    /// No interpolating curve of this degree with well-defined averages was
    /// found for these points because, as far as the solver can tell, none
    /// exists: its control points left the region where the averages are
    /// defined (`left`), or it stalled with the control points of some span
    /// at the edge of every open hemisphere (margin below
    /// `EDGE_MARGIN`). Data that double back on themselves at uniform
    /// parameters, or far-apart neighbours, do this to a cubic. Not the
    /// solver's fault: [`Error::NoConvergence`] is kept for that.
    #[error(
        "interpolation point {point} (t = {t}): no interpolating curve of degree {degree} with \
         well-defined averages exists for these points: the solver's control points {}; \
         {}try centripetal parameters, a lower degree, more points between far-apart ones, \
         or a fitted curve (`sphspline fit`)",
        if *left { "left every open hemisphere near here".to_string() }
        else { format!("stalled at the edge of an open hemisphere near here (margin {margin:.1e})") },
        if *refine { "allow refinement (refine auto or always: more control points than points), or " } else { "" }
    )]
    Infeasible {
        /// Degree of the curve.
        degree: usize,
        /// The interpolation point nearest the span where it happens.
        point: usize,
        /// Its parameter.
        t: f64,
        /// Distance from the origin to the convex hull of that span's
        /// control points (0 when they left every open hemisphere).
        margin: f64,
        /// Whether the iterates left the region (else they stalled at its edge).
        left: bool,
        /// Whether refinement was ruled out (`refine = never`), so that the
        /// message advises allowing it.
        refine: bool,
    },

    /// Two consecutive interpolation points are antipodal (or within
    /// `ANTIPODAL_ANGLE` of it): no shortest arc joins them, so no
    /// refined interpolant can be built between them.
    #[error(
        "points {index} and {} are antipodal: no shortest arc joins them; add a point between \
         them (any point of the half great circle the curve should take)",
        index + 1
    )]
    AntipodalPoints {
        /// Index of the first of the two.
        index: usize,
    },

    /// A parameter (tolerance, iteration cap, sample count, degree...) is invalid.
    #[error("invalid parameter: {0}")]
    InvalidParameter(String),

    /// The knot vector is not valid for the degree and number of control points.
    #[error("invalid knot vector: {0}")]
    InvalidKnots(String),

    /// A curve parameter lies outside the knot domain `[u_k, u_(n+1)]`.
    #[error("parameter t = {t} lies outside the curve's domain [{lo}, {hi}]")]
    OutOfDomain {
        /// The parameter asked for.
        t: f64,
        /// Start of the domain.
        lo: f64,
        /// End of the domain.
        hi: f64,
    },

    /// An extrapolated sample ([`crate::SphereBSpline::with_extrapolation`])
    /// has no value: the critical point of `sum_i w_i theta_i^2 / 2`
    /// (the end span's weights continued to `t`, some negative), followed
    /// from the end of the domain, stops being a strict local minimum, or
    /// the solver loses it, near `near`.
    #[error(
        "parameter t = {t} lies too far outside the curve's domain to extrapolate: continued \
         from its end t = {end}, the end span's weights (some negative) have no average \
         (no strict local minimum of the averaging energy) from about t = {near} on; \
         evaluate nearer the domain"
    )]
    NoExtrapolation {
        /// The parameter asked for.
        t: f64,
        /// The end of the domain it was continued from.
        end: f64,
        /// Where the continuation failed (between `end` and `t`).
        near: f64,
    },

    /// Two consecutive interpolation points coincide.
    #[error("points {index} and {} coincide: chord-length and centripetal parameters give them one parameter; give times (or uniform parameters) for the curve to pass through the point twice", index + 1)]
    DuplicatePoints {
        /// Index of the first of the two.
        index: usize,
    },

    /// The keyframe times given for an interpolation (or the data times of
    /// a fit) do not match the points in number: an open curve takes one
    /// time a point, a closed one `n + 1` for `n` points (the last is when
    /// the loop is back at the first point).
    #[error("{points} points but {times} times: {}", if *closed {
        format!("a closed curve through {points} points takes {} times (the last closes the loop)", points + 1)
    } else {
        "the lengths must match".to_string()
    })]
    TimesMismatch {
        /// Number of points.
        points: usize,
        /// Number of times.
        times: usize,
        /// Whether the curve is closed (`points + 1` times expected).
        closed: bool,
    },

    /// The Hessian of the averaging energy `sum_i w_i d(q, p_i)^2 / 2` is
    /// singular at the average, so quantities defined through it (the
    /// velocity by the implicit function theorem) do not exist there.
    #[error("the Hessian of the averaging energy is singular there, so the velocity (and acceleration) is not defined")]
    SingularHessian,

    /// Interpolation parameters are not finite and strictly increasing.
    #[error("parameter {index}: parameters must be finite and strictly increasing")]
    InvalidParams {
        /// Index of the offending parameter.
        index: usize,
    },

    /// A data time of a fit is less than the one before it.
    #[error("time {index} ({value}) is less than time {} ({previous}): times must be non-decreasing", index - 1)]
    DecreasingTime {
        /// Index of the offending time.
        index: usize,
        /// Its value.
        value: f64,
        /// The time before it.
        previous: f64,
    },

    /// A fit has less data than the curve asked for needs.
    #[error(
        "the fit needs data of positive weight at {needed} distinct times or more, found {found}"
    )]
    TooFewPoints {
        /// Distinct times needed.
        needed: usize,
        /// Distinct times found (or matched to control points).
        found: usize,
    },

    /// No GPU adapter could be found (or the `gpu` backend was asked for on
    /// a machine without one).
    #[error("no GPU adapter available: {0}")]
    NoAdapter(String),

    /// The GPU failed: device lost, out of memory, a validation error, or a
    /// read-back that did not finish in time.
    #[error("GPU error: {0}")]
    Gpu(String),

    /// A request (a count of samples, a size) is more than the library's
    /// limit ([`crate::MAX_SAMPLES`]) or than the memory this process can
    /// allocate ([`crate::check_samples`]); checked before anything is
    /// allocated.
    #[error("too large: {0}")]
    TooLarge(String),

    /// A batch exceeds what the device can hold even when split into chunks.
    #[error("batch too large for the GPU: {0}")]
    BatchTooLarge(String),

    /// Reading or writing a file failed.
    #[error("{path}: {message}")]
    Io {
        /// The file.
        path: String,
        /// What happened.
        message: String,
    },

    /// An error located at one average, curve, span, sample or
    /// interpolation point.
    #[error("{location}: {source}")]
    At {
        /// Where (for example [`Location::Curve`] or [`Location::Span`]).
        location: Location,
        /// What went wrong there.
        source: Box<Error>,
    },
}

impl Error {
    /// Wraps `self` with a location.
    pub fn at(self, location: impl Into<Location>) -> Error {
        Error::At {
            location: location.into(),
            source: Box::new(self),
        }
    }

    /// The innermost error, with every [`Error::At`] location removed.
    pub fn root(&self) -> &Error {
        match self {
            Error::At { source, .. } => source.root(),
            e => e,
        }
    }

    /// The locations wrapping the innermost error, outermost first (for
    /// example `[Curve { index: 3 }, Sample { .. }]`).
    pub fn locations(&self) -> Vec<&Location> {
        let mut out = Vec::new();
        let mut cur = self;
        while let Error::At { location, source } = cur {
            out.push(location);
            cur = source;
        }
        out
    }
}

/// Shorthand for `Result<T, sphspline::Error>`.
pub type Result<T, E = Error> = std::result::Result<T, E>;
