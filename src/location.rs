//! Where in the caller's input an error happened.
//!
//! A [`Location`] wraps an error in [`Error::At`](crate::Error::At): the
//! average, curve, sample, span or interpolation point it concerns, as data a
//! program can match on. Its `Display` is the text the command line has always
//! printed (`curve 3`, `sample 7 (t = 0.5)`), so messages are unchanged.

use std::fmt;

/// The place in the input an error refers to. Indices count from 0 in the
/// order the caller gave the items.
///
/// ```
/// use sphspline::{Error, Location, SphereBSpline};
/// // A polyline (degree 1) whose second leg joins antipodal points: that
/// // span's control points lie in no open hemisphere.
/// let e = SphereBSpline::new(&[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, -1.0, 0.0]], 1, None)
///     .unwrap_err();
/// assert!(matches!(
///     e.locations()[..],
///     [Location::Span { index: 2, lo: 0.5, hi: 1.0, first_control_point: 1 }]
/// ));
/// assert!(matches!(e.root(), Error::IllPosed { .. }));
/// assert!(e.to_string().starts_with("span 2 (t in [0.5, 1], control points 1..=2): "));
/// ```
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum Location {
    /// Point set `index` of a list of averages
    /// ([`Engine::evaluate_average_list`](crate::Engine::evaluate_average_list)).
    Average {
        /// Index of the set.
        index: usize,
    },
    /// Curve `index` of a list of curves
    /// ([`Engine::evaluate_splines`](crate::Engine::evaluate_splines)).
    Curve {
        /// Index of the curve.
        index: usize,
    },
    /// Sample `index` of one curve, at parameter `t` when known.
    Sample {
        /// Index of the sample within its curve.
        index: usize,
        /// Its curve parameter.
        t: Option<f64>,
    },
    /// Explicit sample `index` of a batch (counted among the explicit
    /// samples), asked of curve `curve`.
    BatchSample {
        /// Index among the batch's explicit samples.
        index: usize,
        /// The curve it asks for.
        curve: usize,
    },
    /// The curve parameter `t` of a single evaluation.
    Param {
        /// The parameter.
        t: f64,
    },
    /// Knot span `index` (`t in [lo, hi]`), whose control points are
    /// `index - degree ..= index`.
    Span {
        /// Index of the span's first knot.
        index: usize,
        /// Its first knot.
        lo: f64,
        /// Its last knot.
        hi: f64,
        /// Its first control point.
        first_control_point: usize,
    },
    /// The velocity (first derivative) of a curve at `t`.
    Velocity {
        /// The parameter.
        t: f64,
    },
    /// The acceleration (second derivative) of a curve at `t`.
    Acceleration {
        /// The parameter.
        t: f64,
    },
    /// Interpolation point `index` at parameter `t`, during iteration
    /// `iteration` of the interpolation solver.
    InterpolationPoint {
        /// Index of the data point.
        index: usize,
        /// Its parameter.
        t: f64,
        /// The solver iteration.
        iteration: usize,
    },
    /// The interpolating curve as a whole (its construction from the solved
    /// control points).
    InterpolatingCurve,
    /// Data point `index` of a fit, at time `t`.
    DataPoint {
        /// Index of the data point.
        index: usize,
        /// Its time.
        t: f64,
    },
    /// Any other place, described in words.
    Other(String),
}

impl fmt::Display for Location {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Location::Average { index } => write!(f, "average {index}"),
            Location::Curve { index } => write!(f, "curve {index}"),
            Location::Sample { index, t: Some(t) } => write!(f, "sample {index} (t = {t})"),
            Location::Sample { index, t: None } => write!(f, "sample {index}"),
            Location::BatchSample { index, curve } => write!(f, "sample {index}, curve {curve}"),
            Location::Param { t } => write!(f, "t = {t}"),
            Location::Span {
                index,
                lo,
                hi,
                first_control_point,
            } => write!(
                f,
                "span {index} (t in [{lo}, {hi}], control points {first_control_point}..={index})"
            ),
            Location::Velocity { t } => write!(f, "velocity at t = {t}"),
            Location::Acceleration { t } => write!(f, "acceleration at t = {t}"),
            Location::InterpolationPoint {
                index,
                t,
                iteration,
            } => write!(
                f,
                "interpolation point {index} (t = {t}), solver iteration {iteration}"
            ),
            Location::InterpolatingCurve => f.write_str("interpolating curve"),
            Location::DataPoint { index, t } => write!(f, "data point {index} (t = {t})"),
            Location::Other(s) => f.write_str(s),
        }
    }
}

impl From<String> for Location {
    fn from(s: String) -> Self {
        Location::Other(s)
    }
}

impl From<&str> for Location {
    fn from(s: &str) -> Self {
        Location::Other(s.to_string())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn location_display_matches_the_old_messages() {
        assert_eq!(Location::Curve { index: 3 }.to_string(), "curve 3");
        assert_eq!(
            Location::Sample {
                index: 2,
                t: Some(0.5)
            }
            .to_string(),
            "sample 2 (t = 0.5)"
        );
        assert_eq!(
            Location::BatchSample { index: 1, curve: 4 }.to_string(),
            "sample 1, curve 4"
        );
        assert_eq!(
            Location::Span {
                index: 4,
                lo: 0.25,
                hi: 0.5,
                first_control_point: 1
            }
            .to_string(),
            "span 4 (t in [0.25, 0.5], control points 1..=4)"
        );
    }
}
