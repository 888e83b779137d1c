//! `uibo inspect` on the bytes of an MCAP file: every error names the file.
#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;
use uibo_io::inspect::inspect_bytes;

fuzz_target!(|data: &[u8]| {
    let mut out = Vec::new();
    if let Err(e) = inspect_bytes(data, Path::new("fuzz.mcap"), &mut out) {
        assert!(e.chain().contains("fuzz.mcap"));
    }
});
