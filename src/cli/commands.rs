//! The subcommands: each resolves its flags into one [`Config`]
//! (`config.rs`), reads its input, calls the library and writes.

use std::io::Write as _;

use sphspline::batch::AverageBatch;
use sphspline::{Backend, Engine, ValidationReport, ADAPTER_ENV, BACKEND_ENV};

use super::args::{
    AverageArgs, Cli, Command, EvalArgs, FitArgs, InfoArgs, InterpolateArgs, ReportFormat,
    ValidateArgs,
};
use super::averages;
use super::backend::Runner;
use super::bench;
use super::config::Config;
use super::curves::{self, CurveChunks};
use super::demo;
use super::error::{CliError, CliResult, Files, STDOUT};
use super::fit as fitting;
use super::json::{self, Doc, Out};
use super::output;

/// Runs the command line.
pub fn run(cli: Cli) -> CliResult {
    match cli.command {
        Command::Demo(a) => demo::run(&a),
        Command::Average(a) => average(&a),
        Command::Eval(a) => eval(&a),
        Command::Interpolate(a) => interpolate_cmd(&a),
        Command::Fit(a) => fit_cmd(&a),
        Command::Validate(a) => validate(&a),
        Command::Info(a) => info(&a),
        Command::Bench(a) => bench::run(&a),
    }
}

/// Says on standard error how many point sets the GPU left to the CPU for
/// their size (more than [`sphspline::MAX_GPU_SET_POINTS`] points), when
/// the GPU ran: their averages are the CPU's `f64` ones.
fn large_sets_note(backend: &str, sizes: impl Iterator<Item = usize>) {
    let (mut large, mut all) = (0usize, 0usize);
    for n in sizes {
        all += 1;
        large += (n > sphspline::MAX_GPU_SET_POINTS as usize) as usize;
    }
    if backend == "gpu" && large > 0 {
        eprintln!(
            "note: {large} of {all} point sets have more than {} points; the GPU leaves sets that \
             large to the CPU, which averaged them in f64",
            sphspline::MAX_GPU_SET_POINTS
        );
    }
}

/// Says on standard error why `--backend auto` computed work meant for the
/// GPU on the CPU, if it did.
fn handoff_note(runner: &Runner) {
    if let Some(why) = runner.cpu_handoff_reason() {
        eprintln!("note: {why}; --backend auto computes it on the CPU instead");
    }
}

fn average(a: &AverageArgs) -> CliResult {
    let cfg = Config::average(a)?;
    let target = &cfg.target;
    let params = &cfg.iteration;
    let status = cfg.status.as_deref();
    let outcome = |failed: usize, total: usize| {
        let what = if total == 1 { "average" } else { "averages" };
        output::keep_going_outcome(failed, total, what)
    };
    let layout = averages::Layout {
        batch: true,
        algorithm: params.algorithm.name(),
        latlon: a.latlon,
        status,
    };
    if let Some(p) = &a.points {
        // NPY inputs of any size: read, averaged and written a chunk of
        // sets at a time.
        let mut chunks = averages::NpyChunks::open(p, a.weights.as_deref(), a.latlon)?;
        let runner = Runner::new(&cfg.policy, &cfg.iteration, chunks.len())?;
        let (total, n, width) = (chunks.len(), chunks.points_per_set(), chunks.width());
        let failed = averages::write_chunks(
            &mut || chunks.next_chunk(&runner, cfg.keep_going),
            total,
            width,
            target,
            &layout,
            &mut |backend| {
                handoff_note(&runner);
                large_sets_note(backend, std::iter::repeat_n(n, total));
            },
        )?;
        return outcome(failed, total);
    }
    // JSON input: one set parsed whole, or a batch read again a chunk of
    // sets at a time, each averaged and written before the next is read.
    let json = averages::read_json(a.input.as_deref(), a.latlon)?;
    let name = json.input_name().to_string();
    let files = Files::one(&name);
    if let Some(doc) = &json.single {
        let (batch, sets) = averages::parse_json(doc, a.latlon)?;
        let runner = Runner::new(&cfg.policy, &cfg.iteration, sets.len())?;
        let (backend, avgs) = averages::compute(&sets, &runner, files, !batch, cfg.keep_going, 0)?;
        handoff_note(&runner);
        large_sets_note(backend, sets.iter().map(|s| s.points.len() / s.dim.max(1)));
        let dims: Vec<usize> = sets.iter().map(|s| s.dim).collect();
        let (failed, total) = (avgs.iter().filter(|a| a.is_err()).count(), avgs.len());
        averages::write(
            avgs,
            &dims,
            backend,
            target,
            &averages::Layout { batch, ..layout },
        )?;
        return outcome(failed, total);
    }
    let total = json.count;
    let runner = Runner::new(&cfg.policy, &cfg.iteration, total)?;
    let large = json.large;
    let failed = std::thread::scope(|s| -> CliResult<usize> {
        // The sets are read on another thread, a chunk ahead.
        let (tx, rx) = std::sync::mpsc::sync_channel(1);
        let json = &json;
        let reader =
            s.spawn(move || json.stream(&mut |first, sets| tx.send((first, sets)).map_err(|_| ())));
        let mut next = || -> CliResult<Option<averages::Chunk>> {
            let Ok((first, sets)) = rx.recv() else {
                return Ok(None);
            };
            let (backend, items) =
                averages::compute(&sets, &runner, files, false, cfg.keep_going, first)?;
            Ok(Some(averages::Chunk { items, backend }))
        };
        let r = match (target.format, json.dims) {
            // CSV and NPY need one width: as before, the averages' own
            // failures come first, then this.
            (output::Format::Csv | output::Format::Npy, (Some(d), Some((i, other)))) => {
                while next()?.is_some() {}
                Err(CliError::input(format!(
                    "CSV and NPY output need every average in one dimension: average 0 has {d} \
                     coordinates, average {i} has {other} (use JSON)"
                )))
            }
            (_, (d, _)) => {
                let d = d.unwrap_or(3);
                averages::write_chunks(
                    &mut next,
                    total,
                    if a.latlon { 2 } else { d },
                    target,
                    &layout,
                    &mut |backend| {
                        handoff_note(&runner);
                        let sizes =
                            std::iter::repeat_n(sphspline::MAX_GPU_SET_POINTS as usize + 1, large)
                                .chain(std::iter::repeat_n(1, total - large));
                        large_sets_note(backend, sizes);
                    },
                )
            }
        };
        // A reader a chunk ahead stops at its next chunk.
        drop(rx);
        let read = reader.join().expect("the reader thread does not panic");
        let failed = r?;
        read?;
        Ok(failed)
    })?;
    outcome(failed, total)
}

/// Samples and writes the curves of `chunks` as `cfg` says (the picture
/// first, into a temporary file committed after the samples).
fn finish_curves(chunks: &mut CurveChunks, cfg: &Config, title: &str) -> CliResult {
    let s = cfg
        .curves
        .as_ref()
        .expect("a curve command has curve settings");
    // Where the work runs follows the good curves alone: curves that fail
    // under --keep-going leave the others' bytes unchanged.
    let runner = Runner::new(&cfg.policy, &cfg.iteration, chunks.work_samples()?)?;
    // The picture first, into a temporary file: a bad --plot path fails the
    // run before any output is written.
    let more = chunks.unread();
    let picture = cfg
        .plot
        .as_deref()
        .map(|p| curves::plot_jobs(&chunks.first, more, p, title, s.derivs))
        .transpose()?;
    let target = &cfg.target;
    let failed = if s.keep_going {
        curves::write_keep_going(chunks, &runner, target, s.latlon, s.derivs)?
    } else {
        curves::write_jobs(chunks, &runner, target, s.latlon, s.derivs)?;
        0
    };
    handoff_note(&runner);
    if let Some((file, line)) = picture {
        if let Some(f) = file {
            f.commit()?;
        }
        eprintln!("{line}");
    }
    output::keep_going_outcome(failed, chunks.count(), "curves")
}

fn eval(a: &EvalArgs) -> CliResult {
    let cfg = Config::eval(a)?;
    let s = cfg.curves.as_ref().expect("eval has curve settings");
    let mut chunks = match &a.control_points {
        Some(c) => curves::eval_from_npy(c, a.knots.as_deref(), s)?,
        None => curves::parse_eval_all(json::Input::open(a.input.as_deref())?, s)?,
    };
    finish_curves(&mut chunks, &cfg, "sphspline eval")
}

fn interpolate_cmd(a: &InterpolateArgs) -> CliResult {
    let cfg = Config::interpolate(a)?;
    let s = cfg.curves.as_ref().expect("interpolate has curve settings");
    let mut chunks = match &a.points {
        Some(p) => curves::interpolate_from_npy(p, a.params.as_deref(), s)?,
        None => curves::parse_interpolate_all(json::Input::open(a.input.as_deref())?, s)?,
    };
    finish_curves(&mut chunks, &cfg, "sphspline interpolate")
}

fn fit_cmd(a: &FitArgs) -> CliResult {
    let cfg = Config::fit(a)?;
    let s = cfg.curves.as_ref().expect("fit has curve settings");
    let f = cfg.fit.as_ref().expect("fit has fit settings");
    let fitted = match &a.points {
        Some(p) => fitting::from_npy(p, a.times.as_deref(), a.weights.as_deref(), s, f)?,
        None => {
            let (name, text) = output::read_input(a.input.as_deref())?;
            fitting::parse_json(&Doc::parse(&name, text)?, s, f)?
        }
    };
    let indices = fitted.indices();
    let mut chunks = fitted.into_chunks();
    let outcome = finish_curves(&mut chunks, &cfg, "sphspline fit");
    if outcome.is_ok() || cfg.keep_going {
        for (&i, j) in indices.iter().zip(&chunks.first) {
            if let Some(f) = &j.fit {
                eprintln!("{}", f.summary(i));
            }
        }
    }
    outcome
}

/// What `validate` compares.
enum Work {
    Curves(sphspline::batch::CurveBatch),
    Averages(AverageBatch),
}

fn validate(a: &ValidateArgs) -> CliResult {
    let cfg = Config::validate(a)?;
    let s = cfg.curves.as_ref().expect("validate has curve settings");
    let work = match &a.input {
        None => Work::Curves(demo::validation_batch()?),
        Some(p) => {
            let (name, text) = output::read_input(Some(p))?;
            let doc = Doc::parse(&name, text)?;
            let first_curve = doc
                .root
                .get("curves")
                .and_then(|c| c.as_array())
                .and_then(|c| c.first());
            let jobs = if doc.root.get("curves").is_none() {
                None
            } else if first_curve.is_some_and(|c| c.get("points").is_some()) {
                Some(curves::parse_interpolate(&doc, s)?)
            } else {
                Some(curves::parse_eval(&doc, s)?)
            };
            match jobs {
                Some(jobs) => {
                    if let Some((i, j)) = jobs
                        .iter()
                        .enumerate()
                        .find(|(_, j)| !matches!(j.curve.dim(), 3 | 4))
                    {
                        return Err(CliError::input(format!(
                            "{name}: curve {i}: validate compares batches of curves on S^2 and \
                             S^3; this one has {} coordinates",
                            j.curve.dim()
                        )));
                    }
                    curves::check_total_samples(&jobs)?;
                    Work::Curves(curves::make_batch(&jobs)?)
                }
                None => {
                    let (_, sets) = averages::parse_json(&doc, a.latlon)?;
                    let mut batch = AverageBatch::new();
                    for (i, s) in sets.iter().enumerate() {
                        s.request()
                            .map_err(|e| e.at(sphspline::Location::Average { index: i }))
                            .and_then(|r| batch.push_request(&r))
                            .map_err(|e| CliError::from_lib(&name, &e))?;
                    }
                    Work::Averages(batch)
                }
            }
        }
    };
    let runner = Runner::new(&cfg.policy, &cfg.iteration, usize::MAX)
        .map_err(|e| CliError::runtime(format!("validate needs a GPU, and there is none: {e}")))?;
    if !runner.is_gpu() {
        return Err(CliError::runtime(format!(
            "validate needs a GPU, but {BACKEND_ENV}={} selects the CPU",
            Runner::env_override().unwrap_or_default()
        )));
    }
    // Items without an answer (points not in an open hemisphere, say)
    // compare equal on both engines and would pass: refuse them first.
    let oracle = Engine::new(Backend::Cpu).map_err(|e| CliError::from_lib("", &e))?;
    let undefined = match &work {
        Work::Curves(b) => oracle
            .evaluate_curves(b, &cfg.iteration)
            .and_then(|o| o.check()),
        Work::Averages(b) => oracle
            .evaluate_averages(b, &cfg.iteration)
            .and_then(|o| o.check()),
    };
    if let Err(e) = undefined {
        let mut e = CliError::from_lib(
            a.input
                .as_ref()
                .map_or(String::new(), |p| p.display().to_string())
                .as_str(),
            &e,
        );
        e.message
            .push_str(": validate compares answers, and this input has none there");
        return Err(e);
    }
    let report = match &work {
        Work::Curves(b) => runner.validate_curves(b),
        Work::Averages(b) => runner.validate_averages(b),
    }
    .expect("the runner has a GPU")
    .map_err(|e| CliError::from_lib("", &e))?;
    // A comparison of no point proves nothing.
    let pass = report.max_error <= a.max_error
        && report.status_mismatches == 0
        && (report.compared > 0 || report.samples == 0);
    let worst = report.worst_sample.map(|i| match &work {
        Work::Curves(b) => {
            let (c, t) = b.sample(i);
            format!("sample {i}: curve {c}, t = {t}")
        }
        Work::Averages(_) => format!("average {i}"),
    });
    let text = match a.format {
        ReportFormat::Text => report_text(&report, worst.as_deref(), a.max_error, pass),
        ReportFormat::Json => Out::Obj(vec![
            ("adapter", Out::Str(report.adapter.clone())),
            ("samples", Out::Int(report.samples as u64)),
            ("cpu_decided", Out::Int(report.cpu_decided as u64)),
            ("compared", Out::Int(report.compared as u64)),
            ("max_error", Out::Num(report.max_error)),
            ("mean_error", Out::Num(report.mean_error)),
            (
                "worst_sample",
                report
                    .worst_sample
                    .map_or(Out::Str(String::new()), |i| Out::Int(i as u64)),
            ),
            (
                "status_mismatches",
                Out::Int(report.status_mismatches as u64),
            ),
            ("gpu_seconds", Out::Num(report.gpu_time.as_secs_f64())),
            ("cpu_seconds", Out::Num(report.cpu_time.as_secs_f64())),
            ("max_error_allowed", Out::Num(a.max_error)),
            ("pass", Out::Str(if pass { "yes" } else { "no" }.into())),
        ])
        .to_text(),
    };
    output::write_stdout(text.as_bytes())?;
    if pass {
        Ok(())
    } else {
        Err(CliError::runtime(format!(
            "validation failed: max error {:e} rad (allowed {:e}), {} status mismatches, {} of \
             {} samples compared",
            report.max_error,
            a.max_error,
            report.status_mismatches,
            report.compared,
            report.samples
        )))
    }
}

fn report_text(r: &ValidationReport, worst: Option<&str>, allowed: f64, pass: bool) -> String {
    let mut o = String::new();
    let mut line = |k: &str, v: String| o.push_str(&format!("{k:<19} {v}\n"));
    line("adapter", r.adapter.clone());
    line("samples", r.samples.to_string());
    line(
        "cpu_decided",
        format!(
            "{} (left to the CPU by the GPU; not compared)",
            r.cpu_decided
        ),
    );
    line(
        "compared",
        format!(
            "{} (converged on both engines, computed by the GPU)",
            r.compared
        ),
    );
    line(
        "max error",
        format!(
            "{:.3e} rad{}",
            r.max_error,
            worst.map(|w| format!(" ({w})")).unwrap_or_default()
        ),
    );
    line("mean error", format!("{:.3e} rad", r.mean_error));
    line("status mismatches", r.status_mismatches.to_string());
    line(
        "time",
        format!(
            "GPU {:.1} ms, CPU {:.1} ms",
            r.gpu_time.as_secs_f64() * 1e3,
            r.cpu_time.as_secs_f64() * 1e3
        ),
    );
    line(
        "result",
        if pass {
            format!("PASS: max error {:.3e} rad <= {allowed:e} rad", r.max_error)
        } else {
            format!(
                "FAIL: max error {:.3e} rad, allowed {allowed:e} rad, {} status mismatches, {} \
                 compared",
                r.max_error, r.status_mismatches, r.compared
            )
        },
    );
    o
}

fn info(a: &InfoArgs) -> CliResult {
    let adapters = sphspline::enumerate_adapters();
    let engine = Engine::new(Backend::Auto);
    let used = engine.as_ref().ok().and_then(|e| e.gpu_adapter_info());
    let used_index = used.as_ref().and_then(|u| {
        adapters.iter().position(|ad| {
            let i = ad.get_info();
            i.name == u.name && i.backend == u.backend && i.device == u.device
        })
    });
    let env = |k: &str| std::env::var(k).ok().filter(|v| !v.is_empty());
    let choice = match (&engine, &used) {
        (Err(e), _) => format!("none: {e}"),
        (Ok(_), Some(u)) => format!("{} ({:?}, {:?})", u.name, u.backend, u.device_type),
        (Ok(e), None) => match e.fallback_reason() {
            Some(r) => format!("the CPU ({r})"),
            None => format!("the CPU ({BACKEND_ENV} selects it)"),
        },
    };
    let feature_names =
        |f: wgpu::Features| -> Vec<String> { f.iter_names().map(|(n, _)| n.to_string()).collect() };
    match a.format {
        ReportFormat::Text => {
            let mut o = String::new();
            o.push_str(&format!("sphspline {}\n", env!("CARGO_PKG_VERSION")));
            o.push_str(&format!(
                "CPU engine        {} threads (f64, A2)\n",
                rayon::current_num_threads()
            ));
            o.push_str(&format!(
                "{BACKEND_ENV:<17} {}\n{ADAPTER_ENV:<17} {}\n",
                env(BACKEND_ENV).unwrap_or_else(|| "(not set)".into()),
                env(ADAPTER_ENV).unwrap_or_else(|| "(not set)".into())
            ));
            o.push_str(&format!("GPU adapters      {} found\n", adapters.len()));
            for (k, ad) in adapters.iter().enumerate() {
                let i = ad.get_info();
                let f64s = ad.features().contains(wgpu::Features::SHADER_F64);
                o.push_str(&format!(
                    "  [{k}]{} {} ({:?}, {:?}, driver {} {}) SHADER_F64: {}\n",
                    if Some(k) == used_index { " *" } else { "" },
                    i.name,
                    i.backend,
                    i.device_type,
                    i.driver,
                    i.driver_info,
                    if f64s { "yes" } else { "no" }
                ));
            }
            o.push_str(&format!("would use         {choice}\n"));
            if let Some(k) = used_index {
                let ad = &adapters[k];
                let l = ad.limits();
                o.push_str("limits\n");
                for (n, v) in limits_list(&l) {
                    o.push_str(&format!("  {n:<42} {v}\n"));
                }
                let f = ad.features();
                o.push_str(&format!(
                    "features          SHADER_F64: {}\n",
                    if f.contains(wgpu::Features::SHADER_F64) {
                        "yes"
                    } else {
                        "no (the kernels compute in f32)"
                    }
                ));
                o.push_str(&wrap(&feature_names(f).join(" "), 2, 100));
            }
            output::write_stdout(o.as_bytes())
        }
        ReportFormat::Json => {
            let list = adapters
                .iter()
                .enumerate()
                .map(|(k, ad)| {
                    let i = ad.get_info();
                    Out::Obj(vec![
                        ("name", Out::Str(i.name.clone())),
                        ("backend", Out::Str(format!("{:?}", i.backend))),
                        ("device_type", Out::Str(format!("{:?}", i.device_type))),
                        (
                            "driver",
                            Out::Str(format!("{} {}", i.driver, i.driver_info)),
                        ),
                        (
                            "used",
                            Out::Str(if Some(k) == used_index { "yes" } else { "no" }.into()),
                        ),
                        (
                            "shader_f64",
                            Out::Str(
                                if ad.features().contains(wgpu::Features::SHADER_F64) {
                                    "yes"
                                } else {
                                    "no"
                                }
                                .into(),
                            ),
                        ),
                        (
                            "features",
                            Out::Arr(
                                feature_names(ad.features())
                                    .into_iter()
                                    .map(Out::Str)
                                    .collect(),
                            ),
                        ),
                        (
                            "limits",
                            Out::Obj(
                                limits_list(&ad.limits())
                                    .into_iter()
                                    .map(|(n, v)| (n, Out::Int(v)))
                                    .collect(),
                            ),
                        ),
                    ])
                })
                .collect();
            let doc = Out::Obj(vec![
                ("version", Out::Str(env!("CARGO_PKG_VERSION").into())),
                ("cpu_threads", Out::Int(rayon::current_num_threads() as u64)),
                ("would_use", Out::Str(choice)),
                ("adapters", Out::Arr(list)),
            ]);
            output::write_stdout(doc.to_text().as_bytes())
        }
    }
    .and_then(|_| {
        std::io::stdout()
            .flush()
            .map_err(|e| CliError::write(STDOUT, &e))
    })
}

/// `text` wrapped at `width` columns, each line indented by `indent`.
fn wrap(text: &str, indent: usize, width: usize) -> String {
    let mut o = String::new();
    let mut line = String::new();
    for w in text.split_whitespace() {
        if !line.is_empty() && indent + line.len() + 1 + w.len() > width {
            o.push_str(&format!("{:indent$}{line}\n", ""));
            line.clear();
        }
        if !line.is_empty() {
            line.push(' ');
        }
        line.push_str(w);
    }
    if !line.is_empty() {
        o.push_str(&format!("{:indent$}{line}\n", ""));
    }
    o
}

/// The limits that bound batch sizes.
fn limits_list(l: &wgpu::Limits) -> Vec<(&'static str, u64)> {
    vec![
        ("max_buffer_size", l.max_buffer_size),
        (
            "max_storage_buffer_binding_size",
            l.max_storage_buffer_binding_size,
        ),
        (
            "max_storage_buffers_per_shader_stage",
            l.max_storage_buffers_per_shader_stage as u64,
        ),
        (
            "max_compute_workgroups_per_dimension",
            l.max_compute_workgroups_per_dimension as u64,
        ),
        (
            "max_compute_invocations_per_workgroup",
            l.max_compute_invocations_per_workgroup as u64,
        ),
        (
            "max_compute_workgroup_size_x",
            l.max_compute_workgroup_size_x as u64,
        ),
        (
            "max_compute_workgroup_storage_size",
            l.max_compute_workgroup_storage_size as u64,
        ),
    ]
}
