//! Seeded inputs shared by the benchmarks: points within a given angle of a
//! random centre, random positive weights (as in the seed talk's tables and
//! `../shared/peers/peer_bench.py`).

use rand::{Rng, SeedableRng};
use rand_distr::StandardNormal;

/// A seeded generator, the same on every run.
pub fn rng(seed: u64) -> rand::rngs::StdRng {
    rand::rngs::StdRng::seed_from_u64(seed)
}

/// A uniformly random unit vector in `R^dim`.
pub fn unit(rng: &mut impl Rng, dim: usize) -> Vec<f64> {
    loop {
        let v: Vec<f64> = (0..dim).map(|_| rng.sample(StandardNormal)).collect();
        let l = v.iter().map(|x| x * x).sum::<f64>().sqrt();
        if l > 1e-6 {
            return v.into_iter().map(|x| x / l).collect();
        }
    }
}

/// `n` points uniformly (by area) within `max_angle` radians of `centre`.
pub fn points_around(
    rng: &mut impl Rng,
    centre: &[f64],
    n: usize,
    max_angle: f64,
) -> Vec<Vec<f64>> {
    (0..n)
        .map(|_| {
            let mut v = unit(rng, centre.len());
            let d: f64 = v.iter().zip(centre).map(|(a, b)| a * b).sum();
            v.iter_mut().zip(centre).for_each(|(x, c)| *x -= d * c);
            let l = v.iter().map(|x| x * x).sum::<f64>().sqrt();
            let a = (1.0 - rng.random::<f64>() * (1.0 - max_angle.cos())).acos();
            centre
                .iter()
                .zip(&v)
                .map(|(c, x)| a.cos() * c + a.sin() * x / l)
                .collect()
        })
        .collect()
}

/// `n` random weights in `[0.05, 1)`.
pub fn weights(rng: &mut impl Rng, n: usize) -> Vec<f64> {
    (0..n).map(|_| rng.random_range(0.05..1.0)).collect()
}
