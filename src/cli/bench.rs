//! `sphspline bench`: short versions of the benchmarks
//! ([`super::benchmark`]) on every available backend, printed as a
//! table or as JSON, so that a user sees what their own machine does.

use std::io::{self, IsTerminal};
use std::time::Instant;

use sphspline::{Backend, Engine, BACKEND_ENV};

use super::benchmark::{self, BenchRow, BenchSize};

use super::args::{BenchArgs, BenchSizeArg};
use super::backend::Runner;
use super::config::backend;
use super::demo::thousands;
use super::error::{CliError, CliResult};
use super::output;

/// The library's size for a `--size` value.
fn size(s: BenchSizeArg) -> BenchSize {
    match s {
        BenchSizeArg::Tiny => BenchSize::Tiny,
        BenchSizeArg::Quick => BenchSize::Quick,
        BenchSizeArg::Full => BenchSize::Full,
    }
}

/// The first clause of a "no adapter" message (the rest lists what was
/// tried; `sphspline info` shows it all).
fn short_reason(e: &str) -> &str {
    e.split(';').next().unwrap_or(e).trim()
}

/// Runs the benchmark.
pub fn run(a: &BenchArgs) -> CliResult {
    let chosen = backend(a.backend)
        .with_env_override()
        .map_err(|e| CliError::from_lib("", &e))?;
    let why_cpu = || match Runner::env_override() {
        Some(v) => format!("{BACKEND_ENV}={v} selects the CPU"),
        None => "--backend cpu".to_string(),
    };
    let (gpu, skipped) = match chosen {
        Backend::Cpu => (None, Some(why_cpu())),
        Backend::Gpu => match Engine::new(Backend::Gpu) {
            Ok(g) => (Some(g), None),
            Err(e) => {
                return Err(CliError::runtime(format!(
                    "bench --backend gpu needs a GPU, and there is none: {e}"
                )))
            }
        },
        Backend::Auto => match Engine::new(Backend::Gpu) {
            Ok(g) => (Some(g), None),
            Err(e) => (
                None,
                Some(format!(
                    "{} (`sphspline info` says more)",
                    short_reason(&e.to_string())
                )),
            ),
        },
    };

    let size = size(a.size);
    let terminal = io::stderr().is_terminal();
    if terminal {
        let backends = match &gpu {
            Some(g) => format!("CPU and GPU ({})", g.adapter()),
            None => "CPU".to_string(),
        };
        eprintln!("sphspline bench --size {}: {backends}", size.name());
    }
    let start = Instant::now();
    let mut done = 0usize;
    let mut progress = |r: &BenchRow| {
        done += 1;
        if terminal {
            eprintln!(
                "  [{done:>2}] {} on {}: {} per second ({:.1} s so far)",
                r.workload,
                r.backend,
                thousands(r.samples_per_second.round() as usize),
                start.elapsed().as_secs_f64()
            );
        }
    };
    let rows = benchmark::run(size, gpu.as_ref(), &mut progress)
        .map_err(|e| CliError::from_lib("bench", &e))?;

    let note = skipped.map(|why| format!("GPU rows skipped: {why}"));
    if a.json {
        if let Some(n) = &note {
            eprintln!("{n}");
        }
        let mut text = serde_json::to_string_pretty(&rows)
            .map_err(|e| CliError::runtime(format!("bench: cannot write JSON: {e}")))?;
        text.push('\n');
        output::write_stdout(text.as_bytes())
    } else {
        let mut text = table(&rows);
        if let Some(n) = &note {
            text.push_str(n);
            text.push('\n');
        }
        output::write_stdout(text.as_bytes())
    }
}

/// `x` with three significant digits, without an exponent (`0.00123`,
/// `12.3`, `1234`).
fn sig3(x: f64) -> String {
    if !x.is_finite() || x == 0.0 {
        return format!("{x}");
    }
    let digits = 2 - x.abs().log10().floor() as i32;
    format!("{x:.*}", digits.max(0) as usize)
}

/// The rows as aligned columns under a header.
pub fn table(rows: &[BenchRow]) -> String {
    let header = [
        "workload",
        "backend",
        "adapter",
        "items",
        "samples/s",
        "µs per item",
        "median s",
    ];
    // Text columns left-aligned, numbers right-aligned.
    let right = [false, false, false, true, true, true, true];
    let cells: Vec<[String; 7]> = rows
        .iter()
        .map(|r| {
            [
                r.workload.clone(),
                r.backend.clone(),
                r.adapter.clone(),
                thousands(r.items),
                thousands(r.samples_per_second.round() as usize),
                sig3(r.microseconds_per_item),
                sig3(r.median_seconds),
            ]
        })
        .collect();
    let mut width = header.map(|h| h.chars().count());
    for row in &cells {
        for (w, c) in width.iter_mut().zip(row) {
            *w = (*w).max(c.chars().count());
        }
    }
    let line = |cols: &[&str]| -> String {
        let mut o = String::new();
        for (k, c) in cols.iter().enumerate() {
            if k > 0 {
                o.push_str("  ");
            }
            let pad = " ".repeat(width[k] - c.chars().count());
            if right[k] {
                o.push_str(&pad);
                o.push_str(c);
            } else {
                o.push_str(c);
                if k + 1 < cols.len() {
                    o.push_str(&pad);
                }
            }
        }
        o.push('\n');
        o
    };
    let mut o = line(&header);
    for row in &cells {
        let cols: Vec<&str> = row.iter().map(String::as_str).collect();
        o.push_str(&line(&cols));
    }
    o
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn three_significant_digits() {
        assert_eq!(sig3(0.001234), "0.00123");
        assert_eq!(sig3(12.34), "12.3");
        assert_eq!(sig3(1234.4), "1234");
        assert_eq!(sig3(0.5), "0.500");
    }

    #[test]
    fn table_columns_line_up() {
        let r = BenchRow {
            workload: "w".into(),
            backend: "cpu".into(),
            adapter: "CPU, 2 threads".into(),
            items: 1000,
            samples_per_second: 1.5e6,
            microseconds_per_item: 0.667,
            median_seconds: 6.67e-4,
            runs: 5,
        };
        let t = table(&[r.clone(), BenchRow { items: 10, ..r }]);
        let lines: Vec<&str> = t.lines().collect();
        assert_eq!(lines.len(), 3);
        assert!(lines[0].starts_with("workload  backend  adapter"));
        let ends: Vec<usize> = lines.iter().map(|l| l.chars().count()).collect();
        assert!(ends.iter().all(|&e| e == ends[0]), "{t}");
        assert!(lines[1].contains("1,500,000"));
    }
}
