//! Orientation paths: unit quaternions as spline curves on `S^3`.
//!
//! A rotation is a unit quaternion, stored as the point `[x, y, z, w]` of
//! `S^3` (vector part first, scalar last: the order of glam, scipy and most
//! game engines). `q` and `-q` are the same rotation, so before a spline is
//! built through key orientations, signs are flipped so that neighbouring
//! keys have `q_i . q_(i-1) >= 0`; otherwise the curve would take the long
//! way round.
//!
//! Because spherical averages are invariant under rotations of `S^3`, and
//! left and right multiplication by a unit quaternion are such rotations, the
//! resulting orientation curves do not depend on the choice of world or body
//! frame.

use glam::{DQuat, DVec3};

use crate::error::{Error, Result};
use crate::interpolate::{interpolate, Interpolant, InterpolationParams};
use crate::SphereBSpline;

/// The point `[x, y, z, w]` of `S^3` for a quaternion.
///
/// ```
/// use glam::DQuat;
/// use sphspline::{point_to_quat, quat_to_point};
/// let q = DQuat::from_rotation_x(0.5);
/// let p = quat_to_point(q); // vector part first, scalar last
/// assert_eq!(p, [0.25f64.sin(), 0.0, 0.0, 0.25f64.cos()]);
/// assert_eq!(point_to_quat(&p)?, q);
/// # Ok::<(), sphspline::Error>(())
/// ```
pub fn quat_to_point(q: DQuat) -> [f64; 4] {
    [q.x, q.y, q.z, q.w]
}

/// The quaternion of a point `[x, y, z, w]` of `S^3`.
///
/// # Errors
/// [`Error::DimensionMismatch`] unless `p` has 4 coordinates.
///
/// ```
/// use sphspline::{point_to_quat, Error};
/// let q = point_to_quat(&[0.0, 0.0, 1.0, 0.0])?; // half a turn about z
/// assert!(q.mul_vec3(glam::DVec3::X).abs_diff_eq(-glam::DVec3::X, 1e-15));
/// let e = point_to_quat(&[0.0, 0.0, 1.0]).unwrap_err();
/// assert_eq!(e, Error::DimensionMismatch { index: 0, expected: 4, found: 3 });
/// # Ok::<(), sphspline::Error>(())
/// ```
pub fn point_to_quat(p: &[f64]) -> Result<DQuat> {
    match p {
        [x, y, z, w] => Ok(DQuat::from_xyzw(*x, *y, *z, *w)),
        _ => Err(Error::DimensionMismatch {
            index: 0,
            expected: 4,
            found: p.len(),
        }),
    }
}

/// Flips the signs of quaternions (in place) so that each has a
/// non-negative dot product with its predecessor: same rotations, shortest
/// arcs between neighbours.
///
/// ```
/// use glam::{DQuat, DVec3};
/// use sphspline::{align_signs, point_to_quat, quat_to_point};
/// let keys = [DQuat::from_rotation_z(0.1), -DQuat::from_rotation_z(0.2)];
/// let mut pts = keys.map(quat_to_point);
/// align_signs(&mut pts);
/// // Neighbours now on one side (q and -q are one rotation, turning alike).
/// assert!(pts[0].iter().zip(&pts[1]).map(|(a, b)| a * b).sum::<f64>() >= 0.0);
/// let v = DVec3::new(1.0, 2.0, 3.0);
/// assert!(point_to_quat(&pts[1])?.mul_vec3(v).abs_diff_eq(keys[1].mul_vec3(v), 1e-15));
/// # Ok::<(), sphspline::Error>(())
/// ```
pub fn align_signs(points: &mut [[f64; 4]]) {
    for i in 1..points.len() {
        let d: f64 = (0..4).map(|k| points[i][k] * points[i - 1][k]).sum();
        if d < 0.0 {
            points[i].iter_mut().for_each(|x| *x = -*x);
        }
    }
}

/// The frame a rotation rate is expressed in.
///
/// For the orientation `q(t)` (body to world), the space-frame rate is
/// `w_s = vec(2 q' conj(q))` and the body-frame rate `w_b = vec(2 conj(q) q')
/// = conj(q) w_s q`. scipy's `RotationSpline(t, 1)` and `(t, 2)` are in the
/// body frame. Since `d/dt (q w_b conj(q)) = q w_b' conj(q) + w_s x w_s`,
/// the accelerations are related by the same rotation: `a_s = q a_b conj(q)`.
///
/// ```
/// use glam::{DQuat, DVec3};
/// use sphspline::{Frame, InterpolationParams, RotationSpline};
/// // A body tipped 90 degrees about x, then turned about the world's z at w rad/s.
/// let (w, tip) = (0.5, DQuat::from_rotation_x(std::f64::consts::FRAC_PI_2));
/// let keys: Vec<DQuat> = (0..4).map(|i| DQuat::from_rotation_z(w * f64::from(i)) * tip).collect();
/// let path = RotationSpline::interpolate(&keys, Some(&[0.0, 1.0, 2.0, 3.0]), &InterpolationParams::default())?;
/// // The world sees a turn about z; the body, about its own y (the tip takes z to y).
/// let space = path.angular_velocity_in(1.3, Frame::Space)?;
/// let body = path.angular_velocity_in(1.3, Frame::Body)?;
/// assert!(space.abs_diff_eq(DVec3::new(0.0, 0.0, w), 1e-12));
/// assert!(body.abs_diff_eq(DVec3::new(0.0, w, 0.0), 1e-12));
/// # Ok::<(), sphspline::Error>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Hash)]
pub enum Frame {
    /// The world (space, fixed) frame.
    #[default]
    Space,
    /// The moving body's own frame (scipy's `RotationSpline`).
    Body,
}

/// An orientation spline: a B-spline curve on `S^3` through key rotations.
///
/// ```
/// use glam::{DQuat, DVec3};
/// use sphspline::{InterpolationParams, RotationSpline};
/// // A steady turn about z, pi/3 radians a second, keyed every second.
/// let w = std::f64::consts::FRAC_PI_3;
/// let keys: Vec<DQuat> = (0..4).map(|i| DQuat::from_rotation_z(w * i as f64)).collect();
/// let times = [0.0, 1.0, 2.0, 3.0];
/// let path = RotationSpline::interpolate(&keys, Some(&times), &InterpolationParams::default())?;
/// // Keys on one great circle of S^3 at even times: the spline is that
/// // uniform rotation, between the keys too.
/// let t = 1.7;
/// assert!(path.eval(t)?.abs_diff_eq(DQuat::from_rotation_z(w * t), 1e-12));
/// assert!(path.angular_velocity(t)?.abs_diff_eq(DVec3::new(0.0, 0.0, w), 1e-12));
/// # Ok::<(), sphspline::Error>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct RotationSpline {
    interp: Interpolant,
}

impl RotationSpline {
    /// The spline through `keys` (signs aligned first), at the given `times`
    /// (strictly increasing, for example keyframe times in seconds) or at
    /// parameters from `params.parametrization` when `times` is `None`.
    ///
    /// With `params.closed` the spline is a loop (a periodic B-spline on
    /// `S^3`, `C^(k-1)` across the seam) and `times` has one more entry
    /// than `keys`: the time at which the loop is back at the first key
    /// (so the period is `times[n] - times[0]`). The loop must close on
    /// `S^3`, not only on `SO(3)`: a motion of an odd number of full turns
    /// (`q -> -q`) is refused.
    pub fn interpolate(
        keys: &[DQuat],
        times: Option<&[f64]>,
        params: &InterpolationParams,
    ) -> Result<Self> {
        let mut pts: Vec<[f64; 4]> = keys.iter().map(|&q| quat_to_point(q)).collect();
        align_signs(&mut pts);
        if params.closed && pts.len() >= 2 {
            let (a, b) = (pts[0], pts[pts.len() - 1]);
            if (0..4).map(|k| a[k] * b[k]).sum::<f64>() < 0.0 {
                // The loop would close on SO(3) but not on S^3 (q -> -q,
                // an odd number of turns): the closed spline's seam would
                // take the long way round.
                return Err(Error::InvalidParameter(format!(
                    "a closed orientation loop must return to its first key on S^3: with signs \
                     aligned, key {} is -q of key 0's side (an odd number of full turns); add \
                     the turn's other half as keys, or use an open spline",
                    pts.len() - 1
                )));
            }
        }
        let interp = interpolate(&pts, times, params)?;
        Ok(RotationSpline { interp })
    }

    /// The same spline, continued outside its key times when `on` (as
    /// scipy's `RotationSpline` always is): see
    /// [`SphereBSpline::with_extrapolation`] for the weights there and
    /// where the orientation is no longer defined. Off, as built, a time
    /// outside the keys is [`Error::OutOfDomain`].
    pub fn with_extrapolation(mut self, on: bool) -> Self {
        self.interp.curve.set_extrapolation(on);
        self
    }

    /// The underlying curve on `S^3`.
    pub fn curve(&self) -> &SphereBSpline {
        &self.interp.curve
    }

    /// The interpolation result (parameters, iterations, residual).
    pub fn interpolant(&self) -> &Interpolant {
        &self.interp
    }

    /// The parameter domain (the first and last key times).
    pub fn domain(&self) -> (f64, f64) {
        self.interp.curve.domain()
    }

    /// The orientation at `t`.
    pub fn eval(&self, t: f64) -> Result<DQuat> {
        point_to_quat(&self.interp.curve.eval(t)?)
    }

    /// The angular velocity at `t` in the space (world) frame, radians per
    /// unit of `t`: the vector part of `2 q'(t) conj(q(t))`.
    pub fn angular_velocity(&self, t: f64) -> Result<DVec3> {
        let q = self.eval(t)?;
        let dq = point_to_quat(&self.interp.curve.velocity(t)?)?;
        let w = (dq * q.conjugate()) * 2.0;
        Ok(DVec3::new(w.x, w.y, w.z))
    }

    /// The angular acceleration at `t` in the space (world) frame, radians
    /// per unit of `t` squared: the derivative of
    /// [`RotationSpline::angular_velocity`], `w' = vec(2 q'' conj(q))` (the
    /// other term, `2 q' conj(q')`, is the real number `2 |q'|^2`). The frame
    /// and units of scipy's `RotationSpline(times, rotations)(t, 2)`.
    pub fn angular_acceleration(&self, t: f64) -> Result<DVec3> {
        self.angular_acceleration_in(t, Frame::Space)
    }

    /// The angular velocity at `t` in the given frame, radians per unit of
    /// `t`. [`Frame::Body`] gives scipy's `RotationSpline(t, 1)`.
    pub fn angular_velocity_in(&self, t: f64, frame: Frame) -> Result<DVec3> {
        let w = self.angular_velocity(t)?;
        Ok(match frame {
            Frame::Space => w,
            Frame::Body => self.eval(t)?.conjugate() * w,
        })
    }

    /// The angular acceleration at `t` in the given frame, radians per unit
    /// of `t` squared: the derivative of [`RotationSpline::angular_velocity_in`]
    /// in the same frame. [`Frame::Body`] gives scipy's
    /// `RotationSpline(t, 2)`.
    pub fn angular_acceleration_in(&self, t: f64, frame: Frame) -> Result<DVec3> {
        Ok(rates_at(&self.interp.curve, t, frame)?.2)
    }
}

/// The orientation `q(t)` of the path `curve` (on `S^3`), its angular
/// velocity `vec(2 q' conj(q))` and angular acceleration
/// `vec(2 q'' conj(q))` (space frame; turned by `conj(q)` into the body
/// frame), from one call of [`SphereBSpline::derivatives`].
pub(crate) fn rates_at(
    curve: &SphereBSpline,
    t: f64,
    frame: Frame,
) -> Result<(DQuat, DVec3, DVec3)> {
    let d = curve.derivatives(t)?;
    let q = point_to_quat(&d.point)?;
    let dq = point_to_quat(&d.velocity)?;
    let ddq = point_to_quat(&d.acceleration)?;
    let vec = |p: DQuat| DVec3::new(p.x, p.y, p.z);
    let w = vec((dq * q.conjugate()) * 2.0);
    let a = vec((ddq * q.conjugate()) * 2.0);
    Ok(match frame {
        Frame::Space => (q, w, a),
        Frame::Body => (q, q.conjugate() * w, q.conjugate() * a),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The angle of the rotation taking `b` to `a`:
    /// `4 atan2(|a - b|, |a + b|)` with the signs aligned, accurate to
    /// rounding at every angle (unlike `acos` of the dot product, whose
    /// test `|a . b| > 1 - 1e-14` lets through 1.4e-7 rad).
    fn rotation_distance(a: DQuat, b: DQuat) -> f64 {
        let b = if a.dot(b) < 0.0 { -b } else { b };
        4.0 * (a - b).length().atan2((a + b).length())
    }

    #[test]
    fn rotation_two_keys_is_slerp() {
        let a = DQuat::from_axis_angle(DVec3::new(1.0, 2.0, 0.5).normalize(), 0.4);
        let b = DQuat::from_axis_angle(DVec3::new(-0.3, 1.0, 0.2).normalize(), 1.9);
        let s =
            RotationSpline::interpolate(&[a, b], None, &InterpolationParams::default()).unwrap();
        assert_eq!(s.curve().degree(), 1);
        // Slerp in closed form, with the S^3 angle measured robustly.
        let theta = 2.0 * (a - b).length().atan2((a + b).length());
        for i in 0..=10 {
            let t = i as f64 / 10.0;
            let want =
                (a * ((1.0 - t) * theta).sin() + b * (t * theta).sin()) * (1.0 / theta.sin());
            let got = s.eval(t).unwrap();
            let d = rotation_distance(want, got);
            assert!(
                d <= 16.0 * f64::EPSILON,
                "t={t}: {want:?} vs {got:?}, {d:e} rad"
            );
        }
    }

    #[test]
    fn rotation_signs_are_aligned() {
        let a = DQuat::from_rotation_z(0.1);
        let b = -DQuat::from_rotation_z(0.5);
        let s =
            RotationSpline::interpolate(&[a, b], None, &InterpolationParams::default()).unwrap();
        let mid = s.eval(0.5).unwrap();
        // The short way: rotation by 0.3 about z, not the long way round
        // (which would be 0.3 + pi, a distance of pi).
        let d = rotation_distance(mid, DQuat::from_rotation_z(0.3));
        assert!(d <= 8.0 * f64::EPSILON, "{mid:?}: {d:e} rad");
    }

    #[test]
    fn rotation_angular_velocity_about_fixed_axis() {
        // Keys rotating about z at a constant rate 0.5 rad per unit time:
        // the spline is exactly that rotation (B-splines reproduce the
        // linear angle), so its angular velocity is (0, 0, 0.5).
        let keys: Vec<DQuat> = (0..6)
            .map(|i| DQuat::from_rotation_z(0.5 * i as f64))
            .collect();
        let times: Vec<f64> = (0..6).map(|i| i as f64).collect();
        let s = RotationSpline::interpolate(&keys, Some(&times), &InterpolationParams::default())
            .unwrap();
        for &t in &[0.0, 0.5, 1.7, 2.5, 4.2, 5.0] {
            let w = s.angular_velocity(t).unwrap();
            assert!(
                (w - DVec3::new(0.0, 0.0, 0.5)).length() <= 1e-14,
                "t={t}: {w:?}"
            );
        }
    }
}
