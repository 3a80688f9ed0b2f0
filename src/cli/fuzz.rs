//! The bodies of the fuzz targets over the command line's readers
//! (`tests/fuzz/fuzz_targets/json_input.rs` and `npy_input.rs` call these),
//! here so that `cargo test` replays the committed corpus through the very
//! same code (`tests/cli/fuzz_corpus.rs`). Errors are fine; a panic, an abort
//! or a hang is a finding.

use super::{averages, curves, fit, json::Doc, npy};
use sphspline::{FitParams, InterpolationParams, Iteration, Parametrization};

/// Any bytes (first byte: flags for `--latlon`, `--samples`, `--degree`,
/// `--closed`, velocities) as the JSON input of `average`, `eval`,
/// `interpolate` and `fit`. A fit that succeeds with a residual that is not
/// a finite angle is a finding too (it panics).
pub fn json_input(data: &[u8]) -> Accepted {
    let mut ok = Accepted::default();
    let Some((&flags, rest)) = data.split_first() else {
        return ok;
    };
    let Ok(text) = std::str::from_utf8(rest) else {
        return ok;
    };
    let latlon = flags & 1 != 0;
    let Ok(doc) = Doc::parse("fuzz.json", text.to_string()) else {
        return ok;
    };
    // Keep each run short: the solver's cost is not what is fuzzed.
    let interpolation = InterpolationParams {
        max_iterations: 20,
        ..InterpolationParams::default()
    };
    let s = curves::Settings {
        samples: (flags & 2 != 0).then_some(5),
        degree: (flags & 4 != 0).then_some(usize::from(flags >> 5)),
        latlon,
        parametrization: Parametrization::Chordal,
        interpolation,
        average: Iteration::default(),
        closed: flags & 8 != 0,
        // The inputs' own "extrapolate" fields reach it; no flag bit is free.
        extrapolate: false,
        derivs: curves::Derivs {
            velocity: flags & 16 != 0,
            acceleration: false,
        },
        keep_going: false,
    };
    ok.average = averages::parse_json(&doc, latlon).is_ok();
    // The passes of `average` over a JSON batch: the same text, streamed.
    let marked = super::json::Marked::new(text.as_bytes());
    let _ = super::json::stream_field(marked, "batch", true, &mut |_| Ok(()));
    if let Ok(jobs) = curves::parse_eval(&doc, &s) {
        ok.eval = curves::check_total_samples(&jobs).is_ok();
    }
    if text.len() < 2000 {
        ok.interpolate = curves::parse_interpolate(&doc, &s).is_ok();
        if small_fits(&doc) {
            let f = fit::FitSettings {
                control_points: None,
                smoothing: None,
                params: FitParams {
                    max_iterations: 20,
                    ..FitParams::default()
                },
            };
            if let Ok(fitted) = fit::parse_json(&doc, &s, &f) {
                for job in &fitted.jobs {
                    let info = job.fit.as_ref().expect("a fitted curve has its data");
                    assert!(
                        info.residuals.iter().all(|r| r.is_finite() && *r >= 0.0),
                        "fit residuals {:?}",
                        info.residuals
                    );
                }
                ok.fit = !fitted.jobs.is_empty();
            }
        }
    }
    ok
}

/// Which commands' readers [`json_input`] ran to the end without an error
/// (for `fit`: with at least one curve fitted), so that a replay of the
/// corpus can tell that its seeds reach what they were written for.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Accepted {
    /// `average`'s reader.
    pub average: bool,
    /// `eval`'s reader and its total-samples check.
    pub eval: bool,
    /// `interpolate`'s reader (which interpolates).
    pub interpolate: bool,
    /// `fit`'s reader (which fits).
    pub fit: bool,
}

/// Whether every curve of `doc` asks for at most 64 control points and
/// degree 8 (or leaves them to the defaults, or gives values `fit` refuses):
/// the fit's cost grows with both (a banded system of `m` control points and
/// bandwidth `k + 1`, solved for each smoothing GCV tries), and up to the
/// command's limits (2^20 and 2^16) a 2,000-byte input could ask for minutes
/// of work that is correct, not a finding.
fn small_fits(doc: &Doc) -> bool {
    let Ok((_, curves)) = curves::top_and_curves(doc) else {
        return true;
    };
    curves.iter().all(|c| {
        let Some(m) = c.as_object() else {
            return true;
        };
        let small = |key: &str, max: u64| match m.get(key) {
            Some(v) => doc.count(v, key).map_or(true, |n| n <= max),
            None => true,
        };
        small("control_points", 64) && small("degree", 8)
    })
}

/// Any bytes as an NPY file, split into point sets and rows as the commands
/// do.
pub fn npy_input(data: &[u8]) {
    let Ok(a) = npy::read_from("fuzz.npy", data, data.len() as u64) else {
        return;
    };
    let len = data.len() as u64;
    for latlon in [false, true] {
        let mut open = || npy::rows_from("fuzz.npy", data, len);
        if let Ok(mut chunks) = averages::NpyChunks::from_rows("fuzz.npy", &mut open, None, latlon)
        {
            while let Ok(Some(_)) = chunks.next_data() {}
        }
    }
    if let Some(&m) = a.shape.first() {
        let _ = curves::check_rows(&a.shape, "fuzz.npy", m, None, "knots");
        let _ = curves::check_rows(&a.shape, "fuzz.npy", m, Some(3), "parameters");
    }
}
