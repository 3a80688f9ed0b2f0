//! The command says why `--backend auto` computed a batch big enough for
//! the GPU on the CPU (`Engine::cpu_handoff_reason`: knots beyond `f32`),
//! on standard error beside its other `--backend auto` notes, and the
//! samples are the CPU's.

use std::process::Command;

const BIN: &str = env!("CARGO_BIN_EXE_sphspline");

fn adapters() -> usize {
    let out = Command::new(BIN)
        .args(["info", "--format", "json"])
        .env_remove("SPHSPLINE_BACKEND")
        .output()
        .unwrap();
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap_or_default();
    v["adapters"].as_array().map_or(0, |a| a.len())
}

#[test]
fn auto_says_why_it_used_the_cpu() {
    if adapters() == 0 {
        sphspline::gpu::skip_gpu_test("`sphspline info` lists none");
        return;
    }
    let d = tempfile::tempdir().unwrap();
    // Knots up to 1e39, beyond the f32 range; 70,000 samples, above the
    // automatic GPU threshold.
    let input = r#"{"curves": [{"control_points": [[1, 0, 0], [0, 1, 0], [0, 0, 1]],
        "knots": [0, 0, 0, 1e39, 1e39, 1e39]}], "samples": 70000}"#;
    std::fs::write(d.path().join("c.json"), input).unwrap();
    let run = |backend: &str| {
        Command::new(BIN)
            .args([
                "eval",
                "c.json",
                "-o",
                &format!("{backend}.npy"),
                "--backend",
                backend,
            ])
            .current_dir(d.path())
            .env_remove("SPHSPLINE_BACKEND")
            .output()
            .unwrap()
    };
    let auto = run("auto");
    let err = String::from_utf8_lossy(&auto.stderr);
    assert!(auto.status.success(), "{err}");
    assert!(
        err.contains("f32") && err.contains("--backend auto computes it on the CPU instead"),
        "{err}"
    );
    let cpu = run("cpu");
    assert!(cpu.status.success());
    assert!(String::from_utf8_lossy(&cpu.stderr).is_empty());
    assert_eq!(
        std::fs::read(d.path().join("auto.npy")).unwrap(),
        std::fs::read(d.path().join("cpu.npy")).unwrap()
    );
}
