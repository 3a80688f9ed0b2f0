//! The fuzz corpus replayed: every committed input of
//! `tests/fuzz/corpus/{json_input,npy_input}/` and every regression input
//! of `tests/fuzz/regressions/` runs through the fuzz target's own body
//! (`sphspline::cli::fuzz`), so that a finding fixed once stays fixed in
//! CI without cargo-fuzz. The `library` target's inputs are `arbitrary`
//! cases that only the fuzz crate decodes, except its fit case, whose bytes
//! after the four that choose it are `sphspline::cli::fuzz::library_fit`'s:
//! the `fit-*` seeds of `corpus/library/` replay through that.

use std::path::Path;

fn inputs(dir: &str) -> Vec<(String, Vec<u8>)> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join(dir);
    let Ok(entries) = std::fs::read_dir(&dir) else {
        return Vec::new();
    };
    let mut out: Vec<(String, Vec<u8>)> = entries
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_file())
        .map(|p| (p.display().to_string(), std::fs::read(&p).unwrap()))
        .collect();
    out.sort();
    out
}

#[test]
fn fuzz_corpus_replays_through_the_targets_without_a_panic() {
    let json = inputs("tests/fuzz/corpus/json_input");
    let npy = inputs("tests/fuzz/corpus/npy_input");
    let regressions: Vec<_> = inputs("tests/fuzz/regressions")
        .into_iter()
        .filter(|(name, _)| name.contains("npy_input"))
        .collect();
    // The committed seeds are there: a replay of nothing would pass.
    assert!(!json.is_empty() && !npy.is_empty(), "no corpus found");
    for (name, data) in &json {
        let ok = sphspline::cli::fuzz::json_input(data);
        // The fit seeds reach the fit's solver: a seed that its reader
        // refused would replay nothing of it.
        if name.contains("/fit") {
            assert!(ok.fit, "{name} was not fitted: {ok:?}");
        }
    }
    // The library target's fit seeds: `ff ff ff ff` chooses its last
    // variant (`Case::Fit`), the rest is the fit's. Each seed is fitted.
    let fits: Vec<_> = inputs("tests/fuzz/corpus/library")
        .into_iter()
        .filter(|(name, _)| name.contains("/fit-"))
        .collect();
    assert!(fits.len() >= 4, "no fit seeds of the library target");
    for (name, data) in &fits {
        let rest = data.strip_prefix(&[0xff; 4][..]).expect("Case::Fit");
        assert!(
            sphspline::cli::fuzz::library_fit(rest),
            "{name} was not fitted"
        );
    }
    for (name, data) in npy.iter().chain(&regressions) {
        let start = std::time::Instant::now();
        sphspline::cli::fuzz::npy_input(data);
        // libFuzzer's -timeout=20 of the README, with room for a slow machine.
        assert!(start.elapsed().as_secs() < 20, "npy_input {name}: a hang");
    }
}
