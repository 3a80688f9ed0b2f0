//! The command-line flags (clap), as given; [`super::commands`] resolves
//! them into what each command runs.

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand, ValueEnum};

const EXIT_CODES: &str = "\
Exit codes: 0 success; 1 runtime failure (GPU or I/O error, a closed standard
output, no convergence, validation above tolerance); 2 invalid input or usage
(nothing is written).

Environment: SPHSPLINE_BACKEND=auto|cpu|gpu overrides --backend.";

/// Spherical weighted averages and B-spline curves on the sphere
/// (Buss & Fillmore, ACM TOG 2001), on the CPU or the GPU.
#[derive(Debug, Parser)]
#[command(
    name = "sphspline",
    version,
    about,
    long_about = "Spherical weighted averages and B-spline curves on the sphere S^d \
(S. R. Buss and J. P. Fillmore, \"Spherical averages and applications to spherical \
splines and interpolation\", ACM TOG 20(2), 2001). Batches of curves on S^2 and S^3 \
run on the GPU when there is one, else on the CPU.\n\nStart with `sphspline demo`.",
    after_help = EXIT_CODES
)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Run the built-in example: interpolating curves as in the talk's
    /// Figures 2 and 3, plus a large random batch on S^2 and S^3; print a
    /// summary and draw a picture.
    #[command(after_help = SHORT_HELP, after_long_help = DEMO_HELP)]
    Demo(DemoArgs),
    /// Spherical weighted average of points (one set, or a batch).
    #[command(after_help = SHORT_HELP, after_long_help = AVERAGE_HELP)]
    Average(AverageArgs),
    /// Sample B-spline curves on the sphere given by control points.
    #[command(after_help = SHORT_HELP, after_long_help = EVAL_HELP)]
    Eval(EvalArgs),
    /// Curves through given points (control points solved for), sampled.
    #[command(after_help = SHORT_HELP, after_long_help = INTERPOLATE_HELP)]
    Interpolate(InterpolateArgs),
    /// Curves fitted to noisy data: least squares, or smoothing with a
    /// weight chosen by cross-validation; sampled, with the residuals.
    #[command(after_help = SHORT_HELP, after_long_help = FIT_HELP)]
    Fit(FitArgs),
    /// Run a batch on the GPU and on the CPU and compare (exit 1 above
    /// --max-error, or without a GPU).
    #[command(after_help = SHORT_HELP, after_long_help = VALIDATE_HELP)]
    Validate(ValidateArgs),
    /// List the GPU adapters, the one that would be used, its limits and
    /// features.
    #[command(after_help = SHORT_HELP, after_long_help = INFO_HELP)]
    Info(InfoArgs),
    /// A quick look at this machine's speed: short versions of the
    /// benchmarks on every available backend, as a table or JSON.
    #[command(after_help = SHORT_HELP, after_long_help = BENCH_HELP)]
    Bench(BenchArgs),
}

/// `--backend`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum, Default)]
pub enum BackendArg {
    /// The GPU if there is an adapter and the batch has at least 65,536
    /// samples (or averages), else the CPU.
    #[default]
    Auto,
    /// The CPU engine (f64).
    Cpu,
    /// The GPU engine (f32); an error without an adapter.
    Gpu,
}

/// `--algorithm`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum AlgorithmArg {
    /// Tangent-plane fixed point (linear convergence).
    A1,
    /// Newton's method, safeguarded (quadratic convergence; the CPU default).
    A2,
}

/// `--precision`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum PrecisionArg {
    /// The GPU answers in f32 (about 2e-7 rad).
    F32,
    /// The GPU polishes its f32 answers in f64 (within 1e-15 rad of the
    /// CPU); needs SHADER_F64 (else --backend gpu fails, auto uses the CPU).
    F64,
}

/// `--parametrization`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ParametrizationArg {
    /// Equally spaced parameters, t_i = i / n.
    Uniform,
    /// Proportional to the geodesic distance between points (chord length).
    Chordal,
    /// Proportional to the square root of the distance.
    Centripetal,
}

/// `--refine`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum RefineArg {
    /// The classic interpolant (a control point per point) when it exists
    /// and evaluates soundly, else a refined one.
    Auto,
    /// Only the classic interpolant: exit 2 when none exists.
    Never,
    /// Always a refined interpolant (more control points than points).
    Always,
}

/// `--format`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum FormatArg {
    /// JSON (the default on standard output).
    Json,
    /// Comma-separated values with a header row.
    Csv,
    /// NumPy .npy arrays (f64, little-endian); needs --output.
    Npy,
}

/// `validate --format`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum, Default)]
pub enum ReportFormat {
    /// A few lines of text.
    #[default]
    Text,
    /// One JSON object.
    Json,
}

/// Backend and iteration knobs, shared by the computing commands.
#[derive(Debug, Clone, Args)]
pub struct EngineArgs {
    /// Which engine evaluates the batch.
    #[arg(long, value_enum, default_value_t = BackendArg::Auto)]
    pub backend: BackendArg,
    /// Iteration for each spherical average (default: a2 on the CPU, the
    /// GPU engine's own choice on the GPU).
    #[arg(long, value_enum)]
    pub algorithm: Option<AlgorithmArg>,
    /// Stopping tolerance in radians: for average and eval, of each
    /// average's residual |sum w_i log_q(p_i)| (default 1e-15; on the GPU,
    /// in f32, no lower than 1e-7); for interpolate, of the largest miss at
    /// the given points (default 1e-14).
    #[arg(long, value_parser = positive_f64)]
    pub tolerance: Option<f64>,
    /// Iteration cap (of each average; for interpolate, of the control-point
    /// solver).
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..))]
    pub max_iterations: Option<u64>,
    /// Arithmetic of the GPU's answers [default: f32]; the CPU always
    /// computes in f64 (so beside --backend cpu the flag is refused).
    #[arg(long, value_enum)]
    pub precision: Option<PrecisionArg>,
}

/// Where and how results are written.
#[derive(Debug, Clone, Args)]
pub struct OutputArgs {
    /// Write the result to FILE (atomically: whole or not at all) instead of
    /// standard output.
    #[arg(short, long, value_name = "FILE")]
    pub output: Option<PathBuf>,
    /// Output format [default: from the extension of --output; JSON on
    /// standard output].
    #[arg(long, value_enum)]
    pub format: Option<FormatArg>,
}

/// `sphspline demo`.
#[derive(Debug, Clone, Args)]
pub struct DemoArgs {
    /// Which engine evaluates the batch.
    #[arg(long, value_enum, default_value_t = BackendArg::Auto)]
    pub backend: BackendArg,
    /// Where to write the picture.
    #[arg(long, value_name = "FILE.svg", default_value = "sphspline-demo.svg")]
    pub plot: PathBuf,
    /// Do not write the picture.
    #[arg(long, conflicts_with = "plot")]
    pub no_plot: bool,
    /// Samples in the random batch (split between S^2 and S^3), at most
    /// 100,000,000.
    #[arg(long, value_name = "N", default_value_t = 300_000)]
    pub size: u64,
    /// A small random batch (20,000 samples), for a fast check.
    #[arg(long, conflicts_with = "size")]
    pub quick: bool,
}

/// `sphspline average`.
#[derive(Debug, Clone, Args)]
pub struct AverageArgs {
    /// JSON input file, or - for standard input.
    #[arg(value_name = "INPUT", conflicts_with = "points")]
    pub input: Option<PathBuf>,
    /// Points as NPY, shape [m, n, d+1]: m sets of n points (instead of INPUT).
    #[arg(long, value_name = "P.npy")]
    pub points: Option<PathBuf>,
    /// Weights as NPY, shape [m, n] (with --points; default: equal weights).
    #[arg(long, value_name = "W.npy", requires = "points")]
    pub weights: Option<PathBuf>,
    /// Points are [latitude, longitude] in degrees (on S^2), in and out.
    #[arg(long)]
    pub latlon: bool,
    /// Go on past items that fail (the help text says how they are marked).
    #[arg(long, help = KEEP_GOING_SHORT, long_help = KEEP_GOING_LONG)]
    pub keep_going: bool,
    #[command(flatten)]
    #[allow(missing_docs)]
    pub engine: EngineArgs,
    #[command(flatten)]
    #[allow(missing_docs)]
    pub out: OutputArgs,
}

/// Sampling and curve-shape flags of `eval` and `interpolate`.
#[derive(Debug, Clone, Args)]
pub struct CurveArgs {
    /// Evenly spaced samples per curve, both ends included (sets or overrides
    /// the input's "samples"; explicit "sample_params" are kept) [default: 64].
    #[arg(long, value_name = "N")]
    pub samples: Option<usize>,
    /// Degree of curves that do not give one [default: 3].
    #[arg(long, value_name = "K")]
    pub degree: Option<usize>,
    /// Points are [latitude, longitude] in degrees (on S^2), in and out.
    #[arg(long)]
    pub latlon: bool,
    /// Draw the curves to FILE: FILE.html writes an interactive viewer (one
    /// self-contained page: the sphere turns and zooms, orientation paths
    /// get a time slider); any other name an SVG of the curves on S^2 or,
    /// without them, of the orientation paths on S^3 (body axes, angular
    /// velocity; acceleration with --derivatives 2). Curves on S^d, d > 3,
    /// are not drawn.
    #[arg(long, value_name = "FILE.svg|FILE.html")]
    pub plot: Option<PathBuf>,
    /// Closed curves (loops: periodic B-splines, C^(k-1) across the seam)
    /// where the input does not say ("closed" in JSON). For eval the knots
    /// are then the n+1 knots of one period; for interpolate the params
    /// number n+1, the last when the loop is back at the first point.
    #[arg(long)]
    pub closed: bool,
    /// Samples outside a curve's domain ("sample_params" in JSON) continue
    /// its end spans' basis polynomials (as scipy's extrapolate=True),
    /// where the input does not say ("extrapolate" in JSON); without it
    /// they are refused (within a few units of rounding of an end they are
    /// that end). The weights there sum to 1 but some are negative: the
    /// sample is the critical point of the averaging energy followed from
    /// the domain's end, refused (exit 2) where it no longer is a strict
    /// minimum. Not for closed curves. Always computed on the CPU.
    #[arg(long)]
    pub extrapolate: bool,
    /// Derivatives written with each sample, as comma-separated orders:
    /// 0 the point (always written), 1 the velocity s'(t), 2 the
    /// acceleration s''(t), both in R^(d+1) (radians per unit of t, and
    /// per unit of t squared), computed on the CPU in f64. JSON: fields
    /// "velocity" and "acceleration"; CSV: columns v_x.. and a_x..; NPY:
    /// columns after the point's, in that order [default: 0].
    #[arg(long, value_name = "ORDERS", value_delimiter = ',',
          value_parser = clap::value_parser!(u8).range(0..=2))]
    pub derivatives: Vec<u8>,
}

/// `sphspline eval`.
#[derive(Debug, Clone, Args)]
pub struct EvalArgs {
    /// JSON input file, or - for standard input.
    #[arg(value_name = "INPUT", conflicts_with = "control_points")]
    pub input: Option<PathBuf>,
    /// Control points as NPY, shape [m, n, d+1]: m curves of n control
    /// points, clamped uniform knots (instead of INPUT).
    #[arg(long, value_name = "C.npy")]
    pub control_points: Option<PathBuf>,
    /// Knots as NPY, shape [m, n+k+1] (with --control-points).
    #[arg(long, value_name = "K.npy", requires = "control_points")]
    pub knots: Option<PathBuf>,
    #[command(flatten)]
    #[allow(missing_docs)]
    pub curve: CurveArgs,
    /// Go on past items that fail (the help text says how they are marked).
    #[arg(long, help = KEEP_GOING_SHORT, long_help = KEEP_GOING_LONG)]
    pub keep_going: bool,
    #[command(flatten)]
    #[allow(missing_docs)]
    pub engine: EngineArgs,
    #[command(flatten)]
    #[allow(missing_docs)]
    pub out: OutputArgs,
}

/// `sphspline interpolate`.
#[derive(Debug, Clone, Args)]
pub struct InterpolateArgs {
    /// JSON input file, or - for standard input.
    #[arg(value_name = "INPUT", conflicts_with = "points")]
    pub input: Option<PathBuf>,
    /// Points to pass through as NPY, shape [m, n, d+1] (instead of INPUT).
    #[arg(long, value_name = "P.npy")]
    pub points: Option<PathBuf>,
    /// Parameter of each point as NPY, shape [m, n], strictly increasing
    /// along each curve (with --points; default: --parametrization).
    #[arg(long, value_name = "T.npy", requires = "points")]
    pub params: Option<PathBuf>,
    /// How the parameters of the points are chosen when not given.
    #[arg(long, value_enum, default_value_t = ParametrizationArg::Chordal)]
    pub parametrization: ParametrizationArg,
    /// Whether a curve may have more control points than points: auto
    /// refines where the classic interpolant does not exist (see --help).
    #[arg(long, value_enum, default_value_t = RefineArg::Auto)]
    pub refine: RefineArg,
    #[command(flatten)]
    #[allow(missing_docs)]
    pub curve: CurveArgs,
    /// Go on past items that fail (the help text says how they are marked).
    #[arg(long, help = KEEP_GOING_SHORT, long_help = KEEP_GOING_LONG)]
    pub keep_going: bool,
    #[command(flatten)]
    #[allow(missing_docs)]
    pub engine: EngineArgs,
    #[command(flatten)]
    #[allow(missing_docs)]
    pub out: OutputArgs,
}

/// `sphspline fit`.
#[derive(Debug, Clone, Args)]
pub struct FitArgs {
    /// JSON input file, or - for standard input.
    #[arg(value_name = "INPUT", conflicts_with = "points")]
    pub input: Option<PathBuf>,
    /// The data as NPY, shape [n, d+1] (one curve) or [m, n, d+1] (instead
    /// of INPUT).
    #[arg(long, value_name = "Y.npy")]
    pub points: Option<PathBuf>,
    /// Time of each data point as NPY, shape [n] or [m, n], non-decreasing
    /// (with --points; default: --parametrization).
    #[arg(long, value_name = "T.npy", requires = "points")]
    pub times: Option<PathBuf>,
    /// Weight of each data point as NPY, shape [n] or [m, n], >= 0 (with
    /// --points; default: all 1).
    #[arg(long, value_name = "W.npy", requires = "points")]
    pub weights: Option<PathBuf>,
    /// Control points of each fitted curve (sets or overrides the input's
    /// "control_points"; "knots" in the input are kept) [default: 10].
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u64).range(1..))]
    pub control_points: Option<u64>,
    /// Smoothing weight lambda >= 0, or "auto" to choose it by generalised
    /// cross-validation (sets or overrides the input's "smoothing")
    /// [default: auto].
    #[arg(long, value_name = "LAMBDA|auto", value_parser = parse_smoothing)]
    pub smoothing: Option<sphspline::Smoothing>,
    /// How the times of the data are chosen when not given.
    #[arg(long, value_enum, default_value_t = ParametrizationArg::Chordal)]
    pub parametrization: ParametrizationArg,
    #[command(flatten)]
    #[allow(missing_docs)]
    pub curve: CurveArgs,
    /// Go on past items that fail (the help text says how they are marked).
    #[arg(long, help = KEEP_GOING_SHORT, long_help = KEEP_GOING_LONG)]
    pub keep_going: bool,
    #[command(flatten)]
    #[allow(missing_docs)]
    pub engine: EngineArgs,
    #[command(flatten)]
    #[allow(missing_docs)]
    pub out: OutputArgs,
}

/// `sphspline validate`.
#[derive(Debug, Clone, Args)]
pub struct ValidateArgs {
    /// An average, eval or interpolate JSON input (told apart by its
    /// fields), or - for standard input [default: the demo's batch].
    #[arg(value_name = "INPUT")]
    pub input: Option<PathBuf>,
    /// Largest angular difference allowed between GPU and CPU, radians.
    #[arg(long, value_name = "RAD", default_value_t = 1e-6, value_parser = positive_f64)]
    pub max_error: f64,
    /// Evenly spaced samples per curve (as for eval) [default: 64].
    #[arg(long, value_name = "N")]
    pub samples: Option<usize>,
    /// Degree of curves that do not give one [default: 3].
    #[arg(long, value_name = "K")]
    pub degree: Option<usize>,
    /// Parametrization of interpolate inputs.
    #[arg(long, value_enum, default_value_t = ParametrizationArg::Chordal)]
    pub parametrization: ParametrizationArg,
    /// Points are [latitude, longitude] in degrees (on S^2).
    #[arg(long)]
    pub latlon: bool,
    /// Iteration for each average on the CPU side (and the GPU, where it
    /// offers a choice).
    #[arg(long, value_enum)]
    pub algorithm: Option<AlgorithmArg>,
    /// Arithmetic of the GPU's answers [default: f32]; with f64, compare
    /// with --max-error down to 1e-15.
    #[arg(long, value_enum)]
    pub precision: Option<PrecisionArg>,
    /// Report format.
    #[arg(long, value_enum, default_value_t = ReportFormat::Text)]
    pub format: ReportFormat,
}

/// `sphspline info`.
#[derive(Debug, Clone, Args)]
pub struct InfoArgs {
    /// Report format.
    #[arg(long, value_enum, default_value_t = ReportFormat::Text)]
    pub format: ReportFormat,
}

/// `bench --size`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum, Default)]
pub enum BenchSizeArg {
    /// Batches of 10,000 samples, fewer repetitions: about a second (a
    /// smoke test).
    Tiny,
    /// Batches of 100,000 samples: about five seconds on two cores.
    #[default]
    Quick,
    /// Batches of 1,000,000 samples, as `cargo bench`: about half a minute
    /// on two cores.
    Full,
}

/// `sphspline bench`.
#[derive(Debug, Clone, Args)]
pub struct BenchArgs {
    /// Which engines to measure: auto = the CPU, and the GPU when there is
    /// an adapter; cpu = the CPU only; gpu = the CPU and the GPU, an error
    /// without an adapter.
    #[arg(long, value_enum, default_value_t = BackendArg::Auto)]
    pub backend: BackendArg,
    /// How long to run.
    #[arg(long, value_enum, default_value_t = BenchSizeArg::Quick)]
    pub size: BenchSizeArg,
    /// Print the rows as a JSON list of objects instead of a table.
    #[arg(long)]
    pub json: bool,
}

fn positive_f64(s: &str) -> Result<f64, String> {
    let v: f64 = s.parse().map_err(|e| format!("{e}"))?;
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(format!("must be a positive finite number, got {s}"))
    }
}

const DEMO_HELP: &str = "\
Needs no input. Builds the talk's examples (4 and 10 points on S^2, each
interpolated with uniform and with chord-length knots) and a batch of random
curves on S^2 and S^3, evaluates them on the best backend (GPU, else CPU),
checks the GPU against the CPU when there is a GPU, prints the backend,
adapter, samples per second and largest angular error, and draws the four
small curves to sphspline-demo.svg (--plot to change, --no-plot to skip).

Example:
  sphspline demo --quick --plot /tmp/demo.svg";

const KEEP_GOING_SHORT: &str =
    "Go on past items that fail: write every item that succeeds, report \
each failure on standard error, mark it in the output, exit 1 if any failed";

const KEEP_GOING_LONG: &str = "\
Go on past items (averages, curves) that fail. Without it the first failure
stops the command and nothing is written. With it every item that succeeds is
written; each failed item gets one line on standard error (its location and
reason, as without the flag) and is marked in the output: in JSON its object
has \"error\": {\"kind\": \"input\" | \"runtime\", \"message\": \"...\"} in place of
its result; in NPY its rows are all zeros (never NaN) and in CSV it has no
rows, and beside a CSV or NPY file S.csv or S.npy a status file S.status.npy
(int32, one code per item: 0 ok, 1 runtime failure such as no convergence,
2 input failure such as no average defined) is written with the outputs, all
of them together. On standard output there is no status file. Exit status 1
if any item failed, 0 if none. Input that cannot be read at all (a malformed
file, a bad flag) still stops the command with exit 2.";

const SHORT_HELP: &str = "--help shows the input and output formats, with examples.";

const AVERAGE_HELP: &str = r#"Input (JSON): points as [x, y, z, ...] (any non-zero length; normalised),
weights optional (equal if absent; non-negative, normalised to sum 1):
  {"points": [[1, 0, 0], [0, 1, 0], [0, 0, 1]], "weights": [1, 2, 3]}
or a batch:
  {"batch": [{"points": [[1, 0, 0], [0, 1, 0]]}, {"points": [[0, 0, 1], [0, 1, 0]]}]}
With --latlon, points are [lat, lon] in degrees: {"points": [[0, 0], [0, 90]]}

Output (JSON), for the first example:
  {"average": [0.31187340599984725, 0.5576809175817036, 0.769237916899111],
   "iterations": 3, "residual": 3.925231146709438e-17, "algorithm": "a2", "backend": "cpu"}
a batch gives {"averages": [<one output, without "backend">, ...], "backend": "cpu"}.
CSV: one row per average: average, coordinates, iterations, residual.
NPY: the averages, shape [m, d+1] (f64).

Big batches as NPY:
  sphspline average --points P.npy --weights W.npy --output A.npy
  (P: [m, n, d+1], W: [m, n], A: [m, d+1]; with --latlon the last axis is 2)

Examples:
  echo '{"points": [[1,0,0],[0,1,0],[0,0,1]], "weights": [1,2,3]}' | sphspline average -
  sphspline average --latlon points.json --output averages.csv"#;

const EVAL_HELP: &str = r#"Input (JSON): curves by control points; "degree" (default 3, or --degree;
lowered for curves with too few points) and "knots" (the full knot vector,
n+k+2 numbers; default clamped uniform on [0, 1]) are optional; samples
evenly spaced over the knot domain ("samples", default 64), or explicit
"sample_params", at the top level or per curve:
  {"curves": [{"control_points": [[1, 0, 0], [0, 1, 0], [0, 0, 1]], "degree": 2}],
   "samples": 3}
  {"curves": [{"control_points": [[1, 0, 0], [0, 1, 0], [0, 0, 1]], "degree": 2,
               "knots": [0, 0, 0, 2, 2, 2], "sample_params": [0, 0.5, 2]}]}
The output of eval and interpolate is itself valid eval input (to resample).
"sample_params" outside the domain are refused unless the curve extrapolates
(--extrapolate, or "extrapolate": true per curve, also for interpolate and fit).

Output (JSON), for the first example:
  {"backend": "cpu", "curves": [{"degree": 2, "knots": [0.0, 0.0, 0.0, 1.0, 1.0, 1.0],
    "control_points": [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
    "samples": [{"t": 0.0, "point": [1.0, 0.0, 0.0]},
                {"t": 0.5, "point": [0.44506728357256076, 0.7770651363860583, 0.44506728357256076]},
                {"t": 1.0, "point": [-5.551115123125784e-17, -5.551115123125784e-17, 1.0]}]}]}
CSV: one row per sample: curve, t, coordinates (x,y,z; x,y,z,w on S^3; lat,lon).
NPY (--output S.npy): the samples of all curves in order, shape [total, d+1],
and S.params.npy, shape [total, 2]: the t and the curve index of each row.

Curves on S^2 and S^3 go through the batch engine (the GPU with --backend gpu,
in f32); curves in other dimensions are sampled on the CPU.

Examples:
  echo '{"curves": [{"control_points": [[1,0,0],[0,1,0],[0,0,1]]}]}' | sphspline eval - --samples 3
  sphspline eval --control-points C.npy --samples 1000 --output S.npy"#;

const FIT_HELP: &str = r#"Input (JSON): per curve the data "points", optionally their "times"
(non-decreasing; default from "parametrization" or --parametrization, on [0, 1])
and "weights" (>= 0, for example 1 / a95^2 for poles; default all 1); the curve:
"control_points" (a count, default 10, on clamped knots evenly spaced over the
times) or "knots", "degree" (default 3), "smoothing" (lambda >= 0, or "auto"
for generalised cross-validation, the default), "closed" (only false for now);
samples as for eval:
  {"curves": [{"points": [[1, 0, 0], [0.8, 0.6, 0.05], [0.3, 0.95, -0.02], [0, 1, 0.1],
               [-0.4, 0.9, 0.2]], "times": [0, 1, 2, 3, 4], "control_points": 4,
               "smoothing": 1e-3}]}
NPY: --points Y.npy [--times T.npy] [--weights W.npy], shapes [n, d+1], [n], [n]
(one curve) or [m, n, d+1], [m, n], [m, n].

The fit minimises sum_k w_k theta(s(t_k), y_k)^2 + lambda R over the control
points, theta the angle in radians, w_k the weights over their mean (only
their ratios count) and R the roughness (second divided differences of the
control points by the log map over the Greville abscissae: zero exactly for a
geodesic at constant speed, the fit at any large lambda); see the library's
`fit`.

Output: as for eval (the fitted curve's degree, knots, control points and
samples, which eval can resample), plus per curve "data" (each point's t,
point, weight and residual in radians) and "fit" (lambda and whether GCV chose
it, iterations, RMS and largest residual, roughness, objective, effective
degrees of freedom, GCV score). CSV and NPY outputs hold the samples; a summary
line per curve goes to standard error. --plot draws the data (dots), the fitted
curve and its control points (circles).

Bad input (too few points for the curve, times decreasing, all weights zero,
data with no open hemisphere) is an error naming the curve and the point, exit 2;
with --keep-going the other curves are fitted and written, the failed ones
marked as for eval."#;

const INTERPOLATE_HELP: &str = r#"Input (JSON): the points each curve passes through, with "parametrization"
(uniform, chordal, centripetal; default --parametrization) or "params" (the
parameter of each point, strictly increasing: keyframe times), and "degree"
(default 3, lowered when there are too few points); samples as for eval:
  {"curves": [{"points": [[1, 0, 0], [0.6, 0.8, 0], [0, 0.8, 0.6]]}], "samples": 5}
  {"curves": [{"points": [[0, 0], [10, 20], [0, 40], [-15, 80]], "params": [0, 1, 2, 4]}]}
(the second with --latlon: points are [lat, lon] in degrees).

Refinement (--refine): the classic interpolant has one control point per
point. It does not exist for every input (a cubic's four control points of a
span must lie in one open hemisphere; neighbours far apart, such as rotation
keys 150 degrees apart, rule that out), and one that does not evaluate soundly
everywhere (a point, evaluated afresh, missed by more than the tolerance, or a
span whose control points come too close to a hemisphere's edge for its
averages) counts as not existing. Then --refine auto (the default) builds a
refined interpolant: points of a smooth auxiliary curve (spherical
Catmull-Rom) are inserted between the given ones until neighbours are at most
0.5 rad apart, and all are interpolated; the curve still passes through every
given point, is C^2 for cubics, and has more control points (and knots) than
points. --refine never exits 2 instead; --refine always refines every curve.
Closed curves are refined alike (the closing interval too). Neighbours that
are antipodal, and equal neighbours under chordal or centripetal parameters,
are errors (exit 2); equal neighbours with "params" or uniform parameters are
a hold.

Output (JSON): as for eval, plus per curve the points passed through with their
parameters, the solver's iterations and its residual (largest miss, radians),
and "construction" ("classic" or "refined");
with --latlon, for [[0, 0], [10, 20], [0, 40], [-15, 80]] and 3 samples:
  {"backend": "cpu", "curves": [{"degree": 3, "knots": [0.0, 0.0, 0.0, 0.0, 1.0, 1.0, 1.0, 1.0],
    "control_points": [[0.0, 0.0], [32.177178474912154, 28.773734211544834], ...],
    "samples": [{"t": 0.0, "point": [0.0, 0.0]},
                {"t": 0.5, "point": [0.7320444330686852, 39.005276819563804]}, ...],
    "interpolated": [{"t": 0.0, "point": [0.0, 0.0]},
                     {"t": 0.25651983471331424, "point": [10.0, 20.0]}, ...],
    "iterations": 16, "residual": 2.073404094338102e-15, "construction": "classic"}]}
CSV and NPY as for eval.

The control points are solved on the CPU in f64; the samples are evaluated by
the batch engine.

Examples:
  echo '{"curves": [{"points": [[1,0,0],[0.6,0.8,0],[0,0.8,0.6]]}]}' \
    | sphspline interpolate - --samples 5 --plot curve.svg
  sphspline interpolate --points P.npy --params T.npy --output S.npy"#;

const VALIDATE_HELP: &str = r#"Input: any average, eval or interpolate JSON input (see their --help),
told apart by its fields; without INPUT, the demo's curves and 50,000 random
samples. The batch runs on the GPU (f32) and on the CPU (f64), and the
results are compared by angle.

Output (text), on Mesa lavapipe (sphspline validate):
  adapter             llvmpipe (LLVM 15.0.6, 256 bits) (Vulkan)
  samples             50432
  cpu_decided         88 (left to the CPU by the GPU; not compared)
  compared            50344 (converged on both engines, computed by the GPU)
  max error           1.232e-7 rad (sample 36307: curve 144, t = 0.8274509803921568)
  mean error          2.296e-8 rad
  status mismatches   0
  time                GPU 43.3 ms, CPU 22.1 ms
  result              PASS: max error 1.232e-7 rad <= 1e-6 rad
Exit code 1 when the error exceeds --max-error, when a sample's status differs
between the engines, when no sample could be compared, or when there is no
GPU (it says so).

Examples:
  sphspline validate
  sphspline validate curves.json --max-error 1e-5 --format json"#;

const BENCH_HELP: &str = r#"Workloads (each run once to warm up, then timed a few times; the median run
is reported):
  one average, N points, S^d (a1|a2)
      single spherical averages, one after another on one thread, with
      algorithm A1 (fixed point) or A2 (Newton): the seed talk's Table 1;
      items are averages.
  interpolate 12 points, S^3: control points | with 256 curve points
      interpolating curves on one thread: solving for the control points,
      then also sampling the curve at 256 points: the talk's Table 2; items
      are curves.
  curve samples, cubic, 12 control points, S^3 | S^2
      a batch of curve samples on all CPU cores (f64) and on the GPU (f32);
      items are samples.
  independent averages, 4 points, S^3
      a batch of unrelated averages, on all CPU cores and on the GPU; items
      are averages.
--size tiny uses batches of 10,000 items (about a second), quick 100,000
(about five seconds on two cores), full 1,000,000 (about half a minute). GPU rows include copying
the batch to the GPU and the results back, not building the device.

Columns: workload, backend (cpu or gpu), adapter (the GPU's name, or the CPU
threads used), items per run, items per second (samples/s), microseconds per
item, median seconds per run. --json prints the same rows as a JSON list of
objects: workload, backend, adapter, items, samples_per_second,
microseconds_per_item, median_seconds, runs.

This is a quick look at what this machine does. The figures in BENCHMARKS.md
come from `cargo bench` (criterion: many samples, warm-up, outlier analysis)
and are the ones to quote.

Examples:
  sphspline bench
  sphspline bench --size tiny --backend cpu --json"#;

const INFO_HELP: &str = "\
Lists every GPU adapter wgpu finds, which one `--backend auto` would use
(or why it would fall back to the CPU), its limits and its features
(SHADER_F64 included), and the CPU threads. Needs no input.

Example:
  sphspline info";

/// `--smoothing`: `auto` or a number `>= 0`.
pub fn parse_smoothing(s: &str) -> Result<sphspline::Smoothing, String> {
    if s.eq_ignore_ascii_case("auto") {
        return Ok(sphspline::Smoothing::Gcv);
    }
    match s.parse::<f64>() {
        Ok(l) if l >= 0.0 && l.is_finite() => Ok(sphspline::Smoothing::Fixed(l)),
        _ => Err(format!(
            "expected \"auto\" or a finite number >= 0, got \"{s}\""
        )),
    }
}
