//! `AverageBatch::from_arrays` checks and normalises its sets in parallel
//! chunks: the batch must equal the one built set by set through
//! `AverageBatch::push` (the sequential path), and a bad input must give the
//! error of the lowest-index bad set, exactly as a sequential pass does.

use proptest::prelude::*;
use sphspline::batch::AverageBatch;

/// The sequential reference: one `push` per set, stopping at the first
/// error.
fn sequential(
    points: &[f64],
    weights: Option<&[f64]>,
    m: usize,
    n: usize,
    dim: usize,
) -> Result<AverageBatch, String> {
    let mut batch = AverageBatch::new();
    let equal = vec![1.0; n];
    for i in 0..m {
        let set: Vec<&[f64]> = (0..n)
            .map(|j| &points[(i * n + j) * dim..(i * n + j + 1) * dim])
            .collect();
        let w = weights.map_or(&equal[..], |w| &w[i * n..(i + 1) * n]);
        batch.push(&set, w).map_err(|e| e.to_string())?;
    }
    Ok(batch)
}

/// What a bad entry is made of.
#[derive(Debug, Clone, Copy)]
enum Bad {
    NanCoordinate,
    ZeroPoint,
    NegativeWeight,
    InfiniteWeight,
    ZeroWeights,
}

fn inputs(
    seed: u64,
    m: usize,
    n: usize,
    dim: usize,
    with_weights: bool,
) -> (Vec<f64>, Option<Vec<f64>>) {
    use rand::{Rng, SeedableRng};
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let points: Vec<f64> = (0..m * n * dim)
        .map(|_| rng.random_range(-2.0..2.0) + 1e-3)
        .collect();
    let weights = with_weights.then(|| {
        (0..m * n)
            .map(|_| rng.random_range(0.01..3.0))
            .collect::<Vec<f64>>()
    });
    (points, weights)
}

fn spoil(
    points: &mut [f64],
    weights: &mut Option<Vec<f64>>,
    n: usize,
    dim: usize,
    at: usize,
    bad: Bad,
) {
    let set = at / n;
    match (bad, weights.as_mut()) {
        (Bad::NanCoordinate, _) | (_, None) => points[at * dim + dim - 1] = f64::NAN,
        (Bad::ZeroPoint, _) => points[at * dim..(at + 1) * dim].fill(0.0),
        (Bad::NegativeWeight, Some(w)) => w[at] = -0.5,
        (Bad::InfiniteWeight, Some(w)) => w[at] = f64::INFINITY,
        (Bad::ZeroWeights, Some(w)) => w[set * n..(set + 1) * n].fill(0.0),
    }
}

fn check(points: &[f64], weights: Option<&[f64]>, m: usize, n: usize, dim: usize) {
    let got = AverageBatch::from_arrays(points, weights, m, n, dim).map_err(|e| e.to_string());
    let want = sequential(points, weights, m, n, dim);
    match (&got, &want) {
        (Ok(a), Ok(b)) => assert!(a == b, "parallel batch differs from the sequential one"),
        (Err(a), Err(b)) => assert_eq!(a, b),
        _ => panic!("from_arrays gave {got:?}, the sequential build {want:?}"),
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]
    #[test]
    fn parallel_batch_equals_the_sequential_one(
        seed in any::<u64>(),
        // Up to 30,000 sets of up to 6 points: up to 22 chunks of 8192 points.
        m in 0usize..30_000,
        n in 1usize..=6,
        four in any::<bool>(),
        with_weights in any::<bool>(),
        spoils in prop::collection::vec((0.0f64..1.0, 0usize..5), 0..4),
    ) {
        let dim = if four { 4 } else { 3 };
        let (mut points, mut weights) = inputs(seed, m, n, dim, with_weights);
        for (pos, kind) in spoils {
            if m == 0 {
                break;
            }
            let at = ((pos * (m * n) as f64) as usize).min(m * n - 1);
            let bad = [
                Bad::NanCoordinate,
                Bad::ZeroPoint,
                Bad::NegativeWeight,
                Bad::InfiniteWeight,
                Bad::ZeroWeights,
            ][kind];
            spoil(&mut points, &mut weights, n, dim, at, bad);
        }
        check(&points, weights.as_deref(), m, n, dim);
    }
}

#[test]
fn the_lowest_bad_set_is_named_when_later_chunks_fail_too() {
    // 40,000 sets of 4 points: 20 chunks. Bad sets in the last chunk, the
    // tenth and the first: the first is named, whichever chunk finishes
    // first.
    let (m, n, dim) = (40_000, 4, 4);
    let (mut points, mut weights) = inputs(9, m, n, dim, true);
    for set in [39_999, 20_011, 2_047, 2_046] {
        spoil(
            &mut points,
            &mut weights,
            n,
            dim,
            set * n + 1,
            Bad::NanCoordinate,
        );
    }
    let err = AverageBatch::from_arrays(&points, weights.as_deref(), m, n, dim)
        .unwrap_err()
        .to_string();
    assert!(err.contains("2046"), "{err}");
    check(&points, weights.as_deref(), m, n, dim);
    // A good batch of the same shape equals the sequential one.
    let (points, weights) = inputs(10, m, n, dim, false);
    check(&points, weights.as_deref(), m, n, dim);
}
