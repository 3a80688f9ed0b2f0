//! Interpolation that cannot succeed is named as such ([`Error::Infeasible`],
//! the input's fault) and kept apart from the solver running out of
//! iterations ([`Error::NoConvergence`]).

use rand::Rng;
use sphspline::random::{points_around, rng, unit};
use sphspline::{interpolate, Error, InterpolationParams, Parametrization, Refine};

/// The generator: 12 keyframes on S^3 within 60 degrees of a random
/// centre, in order of their angle around it (a rough loop).
pub fn rough_loop(r: &mut impl Rng) -> Vec<Vec<f64>> {
    let c = unit(r, 4);
    let mut pts: Vec<(f64, Vec<f64>)> = points_around(r, &c, 12, 60f64.to_radians())
        .into_iter()
        .map(|p| {
            let d: f64 = p.iter().zip(&c).map(|(a, b)| a * b).sum();
            let tang: Vec<f64> = p.iter().zip(&c).map(|(a, b)| a - d * b).collect();
            (tang[0].atan2(tang[1]), p)
        })
        .collect();
    pts.sort_by(|a, b| a.0.total_cmp(&b.0));
    pts.into_iter().map(|x| x.1).collect()
}

/// The classic interpolant only (`refine = never`: the default refines
/// these loops into curves).
fn uniform() -> InterpolationParams {
    InterpolationParams {
        parametrization: Parametrization::Uniform,
        max_iterations: 2000,
        refine: Refine::Never,
        ..Default::default()
    }
}

/// Of 200 rough loops at uniform parameters, the failures are named
/// infeasible (with the point, and advice), and none reads as a bug of the
/// solver's except rare genuine stalls; lower degrees or centripetal
/// parameters then succeed for most of them, as the message suggests.
#[test]
fn rough_loops_that_fail_are_infeasible() {
    let mut r = rng(5);
    let (mut infeasible, mut unconverged, mut ok, mut rescued) = (0, 0, 0, 0);
    for _ in 0..200 {
        let pts = rough_loop(&mut r);
        match interpolate(&pts, None, &uniform()) {
            Ok(_) => ok += 1,
            Err(e) => match e.root() {
                Error::Infeasible {
                    degree, point, t, ..
                } => {
                    infeasible += 1;
                    assert_eq!(*degree, 3);
                    assert!(*point < 12 && (*t - *point as f64 / 11.0).abs() < 1e-12);
                    let msg = e.to_string();
                    for w in [
                        "no interpolating curve of degree 3",
                        "centripetal",
                        "lower degree",
                        "sphspline fit",
                        "allow refinement",
                    ] {
                        assert!(msg.contains(w), "{msg}");
                    }
                    let lower = InterpolationParams {
                        degree: 1,
                        ..uniform()
                    };
                    if interpolate(&pts, None, &lower).is_ok() {
                        rescued += 1;
                    }
                }
                Error::NoConvergence { .. } => unconverged += 1,
                other => panic!("unexpected error {other}"),
            },
        }
    }
    eprintln!("ok {ok}, infeasible {infeasible}, unconverged {unconverged}, rescued by degree 1 {rescued}");
    assert!(infeasible >= 20, "only {infeasible} infeasible");
    assert!(unconverged <= 2, "{unconverged} unconverged");
    // A polyline through the points always exists (consecutive points are
    // within 120 degrees): the advice is sound.
    assert_eq!(rescued, infeasible);
}

/// A feasible input stopped early by the iteration cap is "no convergence",
/// not infeasible; with the default cap the same input converges.
#[test]
fn capped_solver_is_no_convergence_not_infeasible() {
    let mut r = rng(5);
    let mut checked = 0;
    for _ in 0..40 {
        let pts = rough_loop(&mut r);
        if interpolate(&pts, None, &uniform()).is_err() {
            continue;
        }
        let capped = InterpolationParams {
            max_iterations: 1,
            ..uniform()
        };
        let e = interpolate(&pts, None, &capped).unwrap_err();
        assert!(
            matches!(e.root(), Error::NoConvergence { iterations: 1, .. }),
            "{e}"
        );
        checked += 1;
    }
    assert!(checked >= 20);
}
