//! The TOML configuration loader: parse, then every check and conversion `uibo run` makes;
//! the first line is also tried as a `--set KEY=VALUE` assignment on the default config.
#![no_main]

use libfuzzer_sys::fuzz_target;
use uibo_io::config as config_io;

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    if let Some(line) = text.lines().next() {
        let base = config_io::parse(config_io::DEFAULT_CONFIG, "default").unwrap();
        if let Err(e) = config_io::apply_set(&base, line) {
            assert!(e.chain().contains("--set"));
        }
    }
    match config_io::parse(&text, "fuzz.toml") {
        Ok(config) => {
            let _ = config.domain();
            let _ = config.localisation_model();
            let _ = config_io::to_toml(&config);
            let _ = config.check();
        }
        Err(e) => assert!(e.chain().contains("fuzz.toml")),
    }
});
