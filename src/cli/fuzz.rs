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

/// Bytes read in order by [`library_fit`]: small numbers one byte each,
/// values two bytes each (`i16 / 1024`, so that most inputs are points,
/// times and weights a fit takes), or, after the escape `i16::MIN`, the
/// next 8 bytes as any `f64` (NaN, infinities, 1e300, subnormals).
struct Bytes<'a>(&'a [u8]);

impl Bytes<'_> {
    fn byte(&mut self) -> Option<u8> {
        let (&b, rest) = self.0.split_first()?;
        self.0 = rest;
        Some(b)
    }

    fn value(&mut self) -> Option<f64> {
        let v = i16::from_le_bytes([self.byte()?, self.byte()?]);
        if v != i16::MIN {
            return Some(f64::from(v) / 1024.0);
        }
        let mut b = [0u8; 8];
        for x in &mut b {
            *x = self.byte()?;
        }
        Some(f64::from_le_bytes(b))
    }

    fn values(&mut self, n: usize) -> Option<Vec<f64>> {
        (0..n).map(|_| self.value()).collect()
    }
}

/// Any bytes as a call of the library's [`sphspline::fit`] (the `library`
/// fuzz target's fit case, here so that `cargo test` replays its seeds):
/// a header of five bytes (coordinates 2 to 5; degree 0 to 5; control
/// points 0 to 19, or with the high bit knots; flags: times given (as
/// running sums of the values' sizes, or as they are), weights given,
/// fixed smoothing `0`, any value or `10^e` with `e` from -16 to 300, or
/// GCV, the parametrisation; points 0 to 64), then the values (see
/// [`Bytes`]). Returns whether a curve was fitted; a fitted curve with a
/// control point, residual or diagnostic that is not finite is a finding
/// (it panics).
pub fn library_fit(data: &[u8]) -> bool {
    use sphspline::{ControlPoints, Smoothing};
    let mut b = Bytes(data);
    let Some(head) = (0..5).map(|_| b.byte()).collect::<Option<Vec<u8>>>() else {
        return false;
    };
    let dim = 2 + usize::from(head[0] % 4);
    let degree = usize::from(head[1] % 6);
    let flags = head[3];
    let n = usize::from(head[4] % 65);
    let Some(flat) = b.values(n * dim) else {
        return false;
    };
    let points: Vec<&[f64]> = flat.chunks_exact(dim).collect();
    let times = match flags & 3 {
        0 => None,
        1 => b.values(n).map(|v| -> Vec<f64> {
            // Running sums: non-decreasing, as a fit's times must be.
            v.iter()
                .scan(0.0, |t, x| {
                    *t += x.abs();
                    Some(*t)
                })
                .collect()
        }),
        _ => b.values(n),
    };
    let weights = if flags & 4 != 0 {
        b.values(n)
            .map(|v| v.iter().map(|x| x.abs()).collect::<Vec<f64>>())
    } else {
        None
    };
    let smoothing = match (flags >> 3) & 3 {
        0 => Smoothing::Gcv,
        1 => Smoothing::Fixed(0.0),
        2 => Smoothing::Fixed(b.value().unwrap_or(0.0)),
        _ => Smoothing::Fixed(10f64.powi(i32::from(b.byte().unwrap_or(0) % 0x80) * 5 / 2 - 16)),
    };
    let control_points = if head[2] & 0x80 != 0 {
        let len = usize::from(head[2] % 32);
        ControlPoints::Knots(b.values(len).unwrap_or_default())
    } else {
        ControlPoints::Count(usize::from(head[2] % 20))
    };
    let params = FitParams {
        control_points,
        degree,
        smoothing,
        parametrization: match (flags >> 5) % 3 {
            0 => Parametrization::Uniform,
            1 => Parametrization::Chordal,
            _ => Parametrization::Centripetal,
        },
        max_iterations: 20,
        ..FitParams::default()
    };
    let Ok(f) = sphspline::fit(&points, times.as_deref(), weights.as_deref(), &params) else {
        return false;
    };
    let r = &f.report;
    assert!(
        f.curve.control_points().flatten().all(|x| x.is_finite())
            && f.residuals.iter().all(|x| x.is_finite() && *x >= 0.0)
            && [r.rms_residual, r.max_residual, r.rss, r.roughness]
                .iter()
                .all(|x| x.is_finite() && *x >= 0.0)
            && r.lambda >= 0.0
            && r.effective_dof.is_finite(),
        "a fit that is not finite: {:?}",
        r
    );
    true
}
