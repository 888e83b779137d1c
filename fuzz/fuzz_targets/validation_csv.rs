//! The validation CSV of `uibo replay --validation`: what is accepted is finite and
//! consistent; every error names the file.
#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;
use uibo_io::replay::read_validation_from;

fuzz_target!(|data: &[u8]| {
    match read_validation_from(data, Path::new("fuzz.csv")) {
        Ok((points, values)) => {
            assert_eq!(points.nrows(), values.len());
            assert_eq!(points.ncols(), 2);
            assert!(!values.is_empty());
            assert!(points.iter().chain(&values).all(|v| v.is_finite()));
        }
        Err(e) => assert!(e.chain().contains("fuzz.csv")),
    }
});
