//! The flags of a command resolved once into one [`Config`] (ripgrep's
//! `flags/` -> one resolved configuration -> `main.rs::run` is the model):
//! every flag is mapped onto the library's settings here and nowhere else,
//! the output paths are checked, and a flag that would be ignored beside
//! the input given is refused here, before any input is read. The commands
//! then read, call the library with these settings, and write.

use std::path::{Path, PathBuf};

use sphspline::{
    Algorithm, Backend, FitParams, InterpolationParams, Iteration, Parametrization, Policy,
    Precision, Refine,
};

use super::args::{
    AlgorithmArg, AverageArgs, BackendArg, CurveArgs, EngineArgs, EvalArgs, FitArgs, FormatArg,
    InterpolateArgs, OutputArgs, ParametrizationArg, PrecisionArg, RefineArg, ValidateArgs,
};
use super::curves::{self, Derivs};
use super::error::{CliError, CliResult};
use super::fit::FitSettings;
use super::limits;
use super::npy;
use super::output::{self, Format, Target};

/// One command's flags, resolved and checked.
#[derive(Debug, Clone)]
pub struct Config {
    /// Where the results go, in which format.
    pub target: Target,
    /// The status file of `--keep-going` (CSV and NPY output to a file).
    pub status: Option<PathBuf>,
    /// `--keep-going`.
    pub keep_going: bool,
    /// The backend as asked (`SPHSPLINE_BACKEND` overrides it when the
    /// engine is made).
    pub policy: Policy,
    /// Each average's iteration: the algorithm, the precision, and the
    /// tolerance and cap where they are the averages' (`average`, `eval`;
    /// for `interpolate` and `fit` they are the solver's, and the averages
    /// keep the defaults).
    pub iteration: Iteration,
    /// The curve flags (`eval`, `interpolate`, `fit`, `validate`).
    pub curves: Option<curves::Settings>,
    /// `--plot`.
    pub plot: Option<PathBuf>,
    /// The fit's own knobs (`fit`).
    pub fit: Option<FitSettings>,
}

/// The library's backend for a `--backend` value.
pub fn backend(choice: BackendArg) -> Backend {
    match choice {
        BackendArg::Auto => Backend::Auto,
        BackendArg::Cpu => Backend::Cpu,
        BackendArg::Gpu => Backend::Gpu,
    }
}

/// The library's parametrization for a flag value.
fn parametrization(p: ParametrizationArg) -> Parametrization {
    match p {
        ParametrizationArg::Uniform => Parametrization::Uniform,
        ParametrizationArg::Chordal => Parametrization::Chordal,
        ParametrizationArg::Centripetal => Parametrization::Centripetal,
    }
}

fn algorithm(a: Option<AlgorithmArg>) -> Option<Algorithm> {
    a.map(|a| match a {
        AlgorithmArg::A1 => Algorithm::A1,
        AlgorithmArg::A2 => Algorithm::A2,
    })
}

fn precision(p: Option<PrecisionArg>) -> Option<Precision> {
    p.map(|p| match p {
        PrecisionArg::F32 => Precision::F32,
        PrecisionArg::F64 => Precision::F64,
    })
}

/// An iteration cap as the library counts it.
fn cap(m: u64) -> usize {
    usize::try_from(m).unwrap_or(usize::MAX)
}

/// The averages' iteration for the engine flags; `--tolerance` and
/// `--max-iterations` are the averages' when `averages` (else the
/// defaults).
fn iteration(e: &EngineArgs, averages: bool) -> Iteration {
    let d = Iteration::default();
    let (tolerance, max_iterations) = if averages {
        (e.tolerance, e.max_iterations)
    } else {
        (None, None)
    };
    Iteration {
        algorithm: algorithm(e.algorithm).unwrap_or(d.algorithm),
        tolerance: tolerance.unwrap_or(d.tolerance),
        max_iterations: max_iterations.map_or(d.max_iterations, cap),
        precision: precision(e.precision).unwrap_or(d.precision),
    }
}

/// The averages' iteration for the engine flags of a command (see
/// [`iteration`]), refusing `--precision` beside `--backend cpu`: the
/// CPU computes in `f64` whatever it says, so the flag would be ignored.
fn engine_flags(e: &EngineArgs, averages: bool) -> CliResult<Iteration> {
    if e.precision.is_some() && e.backend == BackendArg::Cpu {
        return Err(CliError::input(
            "--precision sets the arithmetic of the GPU's answers; with --backend cpu it would \
             be ignored (the CPU always computes in f64)",
        ));
    }
    Ok(iteration(e, averages))
}

/// A flag that only goes with an NPY input, given beside a JSON input,
/// would be ignored: a usage error.
fn ignored_flag(flag: &str, given: bool, needs: &str, has: bool) -> CliResult {
    if given && !has {
        return Err(CliError::input(format!(
            "{flag} goes with {needs}; beside a JSON input it would be ignored \
             (put the values in the JSON, or give the input as {needs})"
        )));
    }
    Ok(())
}

/// The curve flags, resolved (`interpolating`: `--tolerance` and
/// `--max-iterations` are the interpolation solver's).
fn curve_settings(
    c: &CurveArgs,
    e: &EngineArgs,
    par: ParametrizationArg,
    interpolating: bool,
    keep_going: bool,
) -> CliResult<curves::Settings> {
    let algorithm = algorithm(e.algorithm).unwrap_or_default();
    let mut interpolation = InterpolationParams::default();
    interpolation.average.algorithm = algorithm;
    if interpolating {
        if let Some(t) = e.tolerance {
            interpolation.tolerance = t;
        }
        if let Some(m) = e.max_iterations {
            interpolation.max_iterations = cap(m);
        }
    }
    Ok(curves::Settings {
        samples: c
            .samples
            .map(|n| limits::samples("--samples", n as u64))
            .transpose()?,
        degree: c
            .degree
            .map(|k| limits::degree("--degree", k as u64))
            .transpose()?,
        latlon: c.latlon,
        closed: c.closed,
        extrapolate: c.extrapolate,
        derivs: Derivs {
            velocity: c.derivatives.contains(&1),
            acceleration: c.derivatives.contains(&2),
        },
        parametrization: parametrization(par),
        keep_going,
        interpolation,
        average: iteration(e, !interpolating),
    })
}

/// The inputs of a command, for the same-file check: the NPY files when
/// the first is given, else the JSON input (`None` or `-`: standard input).
fn inputs<'a>(json: Option<&'a Path>, npy: [Option<&'a Path>; 3]) -> Vec<Option<&'a Path>> {
    if npy[0].is_some() {
        npy.into_iter().filter(Option::is_some).collect()
    } else {
        vec![json]
    }
}

/// Checks the outputs of a command (the results, the NPY companion of
/// `eval`, `interpolate` and `fit`, the status file of `--keep-going`, the
/// picture) against each other and against its `inputs`, before anything
/// is read or computed.
fn check_paths(
    target: &Target,
    companion: bool,
    plot: Option<&Path>,
    keep_going: bool,
    inputs: &[Option<&Path>],
) -> CliResult {
    let mut paths: Vec<PathBuf> = Vec::new();
    if let Some(p) = &target.path {
        paths.push(p.clone());
        if companion && target.format == Format::Npy {
            paths.push(npy::companion_path(p));
        }
    }
    paths.extend(output::status_output(target, keep_going));
    paths.extend(plot.map(Path::to_path_buf));
    output::check_files(
        &paths.iter().map(|p| p.as_path()).collect::<Vec<_>>(),
        inputs,
    )
}

impl Config {
    fn new(target: Target, keep_going: bool, backend: Backend, iteration: Iteration) -> Config {
        Config {
            status: output::status_output(&target, keep_going),
            target,
            keep_going,
            policy: Policy::from(backend),
            iteration,
            curves: None,
            plot: None,
            fit: None,
        }
    }

    /// `sphspline average`.
    pub fn average(a: &AverageArgs) -> CliResult<Config> {
        let cfg = Config::new(
            target(&a.out)?,
            a.keep_going,
            backend(a.engine.backend),
            engine_flags(&a.engine, true)?,
        );
        check_paths(
            &cfg.target,
            false,
            None,
            a.keep_going,
            &inputs(
                a.input.as_deref(),
                [a.points.as_deref(), a.weights.as_deref(), None],
            ),
        )?;
        ignored_flag(
            "--weights W.npy",
            a.weights.is_some(),
            "--points P.npy",
            a.points.is_some(),
        )?;
        Ok(cfg)
    }

    /// `sphspline eval`.
    pub fn eval(a: &EvalArgs) -> CliResult<Config> {
        let mut cfg = Config::new(
            target(&a.out)?,
            a.keep_going,
            backend(a.engine.backend),
            engine_flags(&a.engine, true)?,
        );
        check_paths(
            &cfg.target,
            true,
            a.curve.plot.as_deref(),
            a.keep_going,
            &inputs(
                a.input.as_deref(),
                [a.control_points.as_deref(), a.knots.as_deref(), None],
            ),
        )?;
        ignored_flag(
            "--knots K.npy",
            a.knots.is_some(),
            "--control-points C.npy",
            a.control_points.is_some(),
        )?;
        cfg.curves = Some(curve_settings(
            &a.curve,
            &a.engine,
            ParametrizationArg::Chordal,
            false,
            a.keep_going,
        )?);
        cfg.plot = a.curve.plot.clone();
        Ok(cfg)
    }

    /// `sphspline interpolate`: `--tolerance` and `--max-iterations` are
    /// the solver's, not the samples'.
    pub fn interpolate(a: &InterpolateArgs) -> CliResult<Config> {
        let mut cfg = Config::new(
            target(&a.out)?,
            a.keep_going,
            backend(a.engine.backend),
            engine_flags(&a.engine, false)?,
        );
        check_paths(
            &cfg.target,
            true,
            a.curve.plot.as_deref(),
            a.keep_going,
            &inputs(
                a.input.as_deref(),
                [a.points.as_deref(), a.params.as_deref(), None],
            ),
        )?;
        ignored_flag(
            "--params T.npy",
            a.params.is_some(),
            "--points P.npy",
            a.points.is_some(),
        )?;
        let mut curves =
            curve_settings(&a.curve, &a.engine, a.parametrization, true, a.keep_going)?;
        curves.interpolation.refine = match a.refine {
            RefineArg::Auto => Refine::Auto,
            RefineArg::Never => Refine::Never,
            RefineArg::Always => Refine::Always,
        };
        cfg.curves = Some(curves);
        cfg.plot = a.curve.plot.clone();
        Ok(cfg)
    }

    /// `sphspline validate`: the GPU, with the algorithm and precision
    /// asked; curves in its input are read with the curve flags it has.
    pub fn validate(a: &ValidateArgs) -> CliResult<Config> {
        let curve = CurveArgs {
            samples: a.samples,
            degree: a.degree,
            latlon: a.latlon,
            plot: None,
            closed: false,
            extrapolate: false,
            derivatives: Vec::new(),
        };
        let engine = EngineArgs {
            backend: BackendArg::Gpu,
            algorithm: a.algorithm,
            tolerance: None,
            max_iterations: None,
            precision: a.precision,
        };
        // The report goes to standard output.
        let stdout = Target {
            path: None,
            format: Format::Json,
        };
        let mut cfg = Config::new(
            stdout,
            false,
            backend(engine.backend),
            iteration(&engine, true),
        );
        // Without --tolerance and --max-iterations, curves to evaluate and
        // curves to interpolate read alike.
        cfg.curves = Some(curve_settings(
            &curve,
            &engine,
            a.parametrization,
            false,
            false,
        )?);
        Ok(cfg)
    }

    /// `sphspline fit`: `--tolerance` and `--max-iterations` are the fit's
    /// step tolerance and cap, not the samples'.
    pub fn fit(a: &FitArgs) -> CliResult<Config> {
        let mut cfg = Config::new(
            target(&a.out)?,
            a.keep_going,
            backend(a.engine.backend),
            engine_flags(&a.engine, false)?,
        );
        check_paths(
            &cfg.target,
            true,
            a.curve.plot.as_deref(),
            a.keep_going,
            &inputs(
                a.input.as_deref(),
                [
                    a.points.as_deref(),
                    a.times.as_deref(),
                    a.weights.as_deref(),
                ],
            ),
        )?;
        // clap's `requires = "points"` does not fire beside INPUT (which
        // conflicts with --points), so these would be silently ignored.
        ignored_flag(
            "--times T.npy",
            a.times.is_some(),
            "--points Y.npy",
            a.points.is_some(),
        )?;
        ignored_flag(
            "--weights W.npy",
            a.weights.is_some(),
            "--points Y.npy",
            a.points.is_some(),
        )?;
        let mut s = curve_settings(&a.curve, &a.engine, a.parametrization, false, a.keep_going)?;
        let mut params = FitParams {
            parametrization: parametrization(a.parametrization),
            ..Default::default()
        };
        params.average.algorithm = s.average.algorithm;
        if let Some(t) = a.engine.tolerance {
            params.step_tolerance = t;
        }
        if let Some(m) = a.engine.max_iterations {
            params.max_iterations = cap(m);
        }
        cfg.fit = Some(FitSettings {
            control_points: a
                .control_points
                .map(|n| limits::control_points("--control-points", n))
                .transpose()?,
            smoothing: a.smoothing,
            params,
        });
        // The fit is read with the averages' flags, the curves sampled with
        // the defaults.
        cfg.plot = a.curve.plot.clone();
        s.average = Iteration {
            algorithm: s.average.algorithm,
            ..Iteration::default()
        };
        cfg.curves = Some(s);
        Ok(cfg)
    }
}

/// Resolves `--output` and `--format`: an explicit format wins, else the
/// extension of the output file (`.json`, `.csv`, `.npy`), else JSON.
fn target(args: &OutputArgs) -> CliResult<Target> {
    let from_ext = |p: &Path| -> CliResult<Format> {
        let ext = p
            .extension()
            .map(|e| e.to_string_lossy().to_ascii_lowercase());
        match ext.as_deref() {
            Some("json") => Ok(Format::Json),
            Some("csv") => Ok(Format::Csv),
            Some("npy") => Ok(Format::Npy),
            _ => Err(CliError::input(format!(
                "cannot tell the output format from the name {}: use a .json, .csv or .npy \
                 extension, or give --format",
                p.display()
            ))),
        }
    };
    let format = match (args.format, &args.output) {
        (Some(FormatArg::Json), _) => Format::Json,
        (Some(FormatArg::Csv), _) => Format::Csv,
        (Some(FormatArg::Npy), _) => Format::Npy,
        (None, Some(p)) => from_ext(p)?,
        (None, None) => Format::Json,
    };
    if format == Format::Npy && args.output.is_none() {
        return Err(CliError::input(
            "NPY output is binary and needs a file: give --output FILE.npy",
        ));
    }
    Ok(Target {
        path: args.output.clone(),
        format,
    })
}
