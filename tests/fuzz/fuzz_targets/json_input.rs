//! The JSON inputs of `average`, `eval` and `interpolate`: any bytes are
//! parsed and read as each command reads them. Errors are fine; a panic,
//! an abort or a hang is a finding.
#![no_main]

use libfuzzer_sys::fuzz_target;
use sphspline::cli::{averages, curves, json::Doc};
use sphspline::{AverageParams, InterpolationParams, Parametrization};

fuzz_target!(|data: &[u8]| {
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
    let mut interpolation = InterpolationParams::default();
    // Keep each run short: the solver's cost is not what is fuzzed.
    interpolation.max_iterations = 20;
    let s = curves::Settings {
        samples: (flags & 2 != 0).then_some(5),
        degree: (flags & 4 != 0).then_some(usize::from(flags >> 5)),
        latlon,
        parametrization: Parametrization::Chordal,
        interpolation,
        average: AverageParams::default(),
        closed: flags & 8 != 0,
        derivs: curves::Derivs {
            velocity: flags & 16 != 0,
            acceleration: false,
        },
        keep_going: false,
    };
    let _ = averages::parse_json(&doc, latlon);
    if let Ok(jobs) = curves::parse_eval(&doc, &s) {
        let _ = curves::check_total_samples(&jobs);
    }
    if text.len() < 2000 {
        let _ = curves::parse_interpolate(&doc, &s);
    }
});
