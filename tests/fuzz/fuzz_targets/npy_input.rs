//! The NPY reader: any bytes are read as an NPY file and split into point
//! sets and rows as the commands do. Errors are fine; a panic, an abort or
//! an allocation beyond the input's size is a finding.
#![no_main]

use libfuzzer_sys::fuzz_target;
use sphspline::cli::{averages, curves, npy};

fuzz_target!(|data: &[u8]| {
    let Ok(a) = npy::read_from("fuzz.npy", data, data.len() as u64) else {
        return;
    };
    for latlon in [false, true] {
        if let Ok(sets) = averages::NpySets::new(a.clone(), "fuzz.npy", None, latlon) {
            let _ = averages::from_npy(&sets);
        }
    }
    if let Some(&m) = a.shape.first() {
        let _ = curves::check_rows(&a.shape, "fuzz.npy", m, None, "knots");
        let _ = curves::check_rows(&a.shape, "fuzz.npy", m, Some(3), "parameters");
    }
});
