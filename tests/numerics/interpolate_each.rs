//! `interpolate_each` (curves of their own lengths, dimensions, degrees,
//! parameter rules, times and closedness, solved in parallel) against
//! calling `interpolate` on each curve alone.

use proptest::prelude::*;
use sphspline::random::{path_around, rng};
use sphspline::{
    interpolate, interpolate_each, InterpolationParams, InterpolationSpec, Location,
    Parametrization,
};

/// One curve's data, owned: points, times (if any) and options.
struct Data {
    points: Vec<Vec<f64>>,
    /// `points` as one row-major array, as a spec takes them.
    flat: Vec<f64>,
    times: Option<Vec<f64>>,
    params: InterpolationParams,
}

impl Data {
    fn spec(&self) -> InterpolationSpec<'_> {
        InterpolationSpec {
            points: &self.flat,
            dim: self.points[0].len(),
            times: self.times.as_deref(),
            params: self.params.clone(),
        }
    }
}

/// A curve of `n` points on `S^(dim-1)` along a path within 60 degrees,
/// with `rule` (0 uniform, 1 chordal, 2 centripetal, 3 keyframe times),
/// `closed`, and, with `broken`, one point made non-finite (or repeated).
fn data(
    seed: u64,
    dim: usize,
    n: usize,
    degree: usize,
    rule: u8,
    closed: bool,
    broken: Option<usize>,
) -> Data {
    let mut r = rng(seed);
    let mut points = path_around(&mut r, dim, n, 60f64.to_radians());
    if let Some(b) = broken {
        let b = b % n;
        if seed.is_multiple_of(2) {
            points[b][0] = f64::NAN;
        } else if b > 0 {
            points[b] = points[b - 1].clone();
        }
    }
    let parametrization = match rule {
        0 => Parametrization::Uniform,
        2 => Parametrization::Centripetal,
        _ => Parametrization::Chordal,
    };
    let times = (rule == 3).then(|| {
        let mut t = 0.0;
        (0..n + usize::from(closed))
            .map(|_| {
                t += rand::Rng::random_range(&mut r, 0.1..1.0);
                t
            })
            .collect()
    });
    Data {
        flat: points.concat(),
        points,
        times,
        params: InterpolationParams {
            degree,
            parametrization,
            closed,
            ..Default::default()
        },
    }
}

fn check(list: &[Data]) {
    let specs: Vec<InterpolationSpec> = list.iter().map(Data::spec).collect();
    let all = interpolate_each(&specs);
    assert_eq!(all.len(), list.len());
    for (i, (d, r)) in list.iter().zip(&all).enumerate() {
        let alone = interpolate(&d.points, d.times.as_deref(), &d.params);
        match (r, alone) {
            (Ok(x), Ok(y)) => assert_eq!(x, &y, "curve {i}"),
            (Err(e), Err(f)) => {
                assert_eq!(e.locations()[0], &Location::Curve { index: i }, "{e}");
                assert_eq!(e, &f.at(Location::Curve { index: i }), "curve {i}");
            }
            (x, y) => panic!("curve {i}: {:?} vs {:?}", x.as_ref().err(), y.err()),
        }
    }
}

#[test]
fn each_curve_is_its_own_interpolation() {
    // Different lengths, dimensions, degrees, rules, times, closed loops,
    // and two bad curves (a non-finite point, a repeated point) that fail
    // alone.
    let list = vec![
        data(1, 3, 6, 3, 1, false, None),
        data(2, 4, 4, 2, 3, false, None),
        data(4, 3, 5, 3, 0, false, Some(2)),
        data(5, 5, 7, 3, 2, false, None),
        data(3, 3, 8, 1, 3, true, None),
        data(6, 4, 9, 3, 1, true, None),
        data(7, 3, 5, 2, 1, false, Some(3)),
        data(8, 3, 2, 3, 1, false, None),
    ];
    check(&list);
    let all = interpolate_each(&list.iter().map(Data::spec).collect::<Vec<_>>());
    let failed: Vec<usize> = (0..list.len()).filter(|&i| all[i].is_err()).collect();
    assert_eq!(failed, [2, 6]);
    assert!(interpolate_each(&[]).is_empty());
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(32))]

    #[test]
    fn random_lists_match_one_by_one(
        curves in prop::collection::vec(
            (any::<u64>(), 3usize..6, 2usize..10, 1usize..5, 0u8..4, any::<bool>(), prop::option::weighted(0.2, 0usize..10)),
            0..6,
        )
    ) {
        let list: Vec<Data> = curves
            .iter()
            .map(|&(seed, dim, n, degree, rule, closed, broken)| data(seed, dim, n, degree, rule, closed, broken))
            .collect();
        check(&list);
    }
}
