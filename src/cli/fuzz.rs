//! The bodies of the fuzz targets over the command line's readers
//! (`tests/fuzz/fuzz_targets/json_input.rs` and `npy_input.rs` call these),
//! here so that `cargo test` replays the committed corpus through the very
//! same code (`tests/cli/fuzz_corpus.rs`). Errors are fine; a panic, an abort
//! or a hang is a finding.

use super::{averages, curves, json::Doc, npy};
use sphspline::{InterpolationParams, Iteration, Parametrization};

/// Any bytes (first byte: flags for `--latlon`, `--samples`, `--degree`,
/// `--closed`, velocities) as the JSON input of `average`, `eval` and
/// `interpolate`.
pub fn json_input(data: &[u8]) {
    let Some((&flags, rest)) = data.split_first() else {
        return;
    };
    let Ok(text) = std::str::from_utf8(rest) else {
        return;
    };
    let latlon = flags & 1 != 0;
    let Ok(doc) = Doc::parse("fuzz.json", text.to_string()) else {
        return;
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
    let _ = averages::parse_json(&doc, latlon);
    // The passes of `average` over a JSON batch: the same text, streamed.
    let marked = super::json::Marked::new(text.as_bytes());
    let _ = super::json::stream_field(marked, "batch", true, &mut |_| Ok(()));
    if let Ok(jobs) = curves::parse_eval(&doc, &s) {
        let _ = curves::check_total_samples(&jobs);
    }
    if text.len() < 2000 {
        let _ = curves::parse_interpolate(&doc, &s);
    }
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
