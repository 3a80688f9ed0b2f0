//! Seeded random inputs: points near a centre, paths, weights, curve
//! batches. The benchmarks, `sphspline bench` and the demo draw from these,
//! so that every figure can be reproduced from its seed.

use rand::{Rng, SeedableRng};
use rand_distr::StandardNormal;

use sphspline::batch::CurveBatch;
use sphspline::Result;

/// A seeded generator, the same on every run and platform.
pub fn rng(seed: u64) -> rand::rngs::StdRng {
    rand::rngs::StdRng::seed_from_u64(seed)
}

/// A uniformly random unit vector in `R^dim`.
pub fn unit(rng: &mut (impl Rng + ?Sized), dim: usize) -> Vec<f64> {
    loop {
        let v: Vec<f64> = (0..dim).map(|_| rng.sample(StandardNormal)).collect();
        let l = v.iter().map(|x| x * x).sum::<f64>().sqrt();
        if l > 1e-6 {
            return v.into_iter().map(|x| x / l).collect();
        }
    }
}

/// A random unit vector orthogonal to the unit vectors in `against`.
fn tangent(rng: &mut (impl Rng + ?Sized), dim: usize, against: &[&[f64]]) -> Vec<f64> {
    loop {
        let mut v = unit(rng, dim);
        for a in against {
            let d: f64 = v.iter().zip(*a).map(|(x, y)| x * y).sum();
            v.iter_mut().zip(*a).for_each(|(x, y)| *x -= d * y);
        }
        let l = v.iter().map(|x| x * x).sum::<f64>().sqrt();
        if l > 1e-6 {
            return v.into_iter().map(|x| x / l).collect();
        }
    }
}

/// `n` points uniformly (by area) within `max_angle` radians of `centre`.
pub fn points_around(
    rng: &mut (impl Rng + ?Sized),
    centre: &[f64],
    n: usize,
    max_angle: f64,
) -> Vec<Vec<f64>> {
    (0..n)
        .map(|_| {
            let v = tangent(rng, centre.len(), &[centre]);
            let a = (1.0 - rng.random::<f64>() * (1.0 - max_angle.cos())).acos();
            centre
                .iter()
                .zip(&v)
                .map(|(c, x)| a.cos() * c + a.sin() * x)
                .collect()
        })
        .collect()
}

/// `n` random weights in `[0.05, 1)`.
pub fn weights(rng: &mut (impl Rng + ?Sized), n: usize) -> Vec<f64> {
    (0..n).map(|_| rng.random_range(0.05..1.0)).collect()
}

/// `n` points within `max_angle` of a random centre, in order along a path:
/// evenly spaced (with jitter) along a random direction from `-max_angle /
/// 1.2` to `max_angle / 1.2`, displaced sideways by up to a third of that.
///
/// Interpolation data come in order along a path. Points in random order
/// within 60 degrees make an interpolating cubic zigzag so far that its
/// control points leave every open hemisphere, where no curve is defined.
pub fn path_around(
    rng: &mut (impl Rng + ?Sized),
    dim: usize,
    n: usize,
    max_angle: f64,
) -> Vec<Vec<f64>> {
    let c = unit(rng, dim);
    let u = tangent(rng, dim, &[&c]);
    let v = tangent(rng, dim, &[&c, &u]);
    let a = max_angle / 1.2;
    (0..n)
        .map(|i| {
            let frac = if n > 1 {
                (i as f64 + rng.random_range(-0.3..0.3)) / (n - 1) as f64
            } else {
                0.5
            };
            let along = a * (2.0 * frac - 1.0);
            let side = rng.random_range(-a / 3.0..a / 3.0);
            let len = (along * along + side * side).sqrt().max(1e-300);
            c.iter()
                .zip(u.iter().zip(&v))
                .map(|(ck, (uk, vk))| len.cos() * ck + len.sin() * (along * uk + side * vk) / len)
                .collect()
        })
        .collect()
}

/// A batch of `curves` curves of `degree` on `S^(dim-1)`, each through
/// `control_points` control points along a path within 60 degrees of a
/// random centre (clamped uniform knots), with `samples` evenly spaced
/// samples each.
pub fn curve_batch(
    seed: u64,
    dim: usize,
    curves: usize,
    control_points: usize,
    degree: usize,
    samples: usize,
) -> Result<CurveBatch> {
    let mut rng = rng(seed);
    let mut batch = CurveBatch::new();
    for _ in 0..curves {
        let pts = path_around(&mut rng, dim, control_points, 60f64.to_radians());
        batch.push_curve(&pts, degree, None, samples)?;
    }
    Ok(batch)
}
