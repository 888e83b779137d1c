//! The experiment files have one copy, in `crates/uibo-sim/experiments/` (embedded by
//! `uibo_sim::presets` so every package builds from its own files); the repository's
//! `experiments/` is a link to that folder, so `uibo run --config experiments/…` keeps working.
//! A checkout where the link became a file or a stale copy fails here.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::Path;

#[test]
fn experiments_is_the_presets_folder_and_every_file_is_a_preset() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let link = root.join("experiments");
    assert!(
        std::fs::symlink_metadata(&link)
            .unwrap()
            .file_type()
            .is_symlink(),
        "experiments/ must link to crates/uibo-sim/experiments, not hold copies"
    );
    assert_eq!(
        std::fs::canonicalize(&link).unwrap(),
        std::fs::canonicalize(root.join("crates/uibo-sim/experiments")).unwrap()
    );
    let mut names: Vec<String> = std::fs::read_dir(&link)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    let mut presets: Vec<&str> = uibo_sim::presets::ALL.iter().map(|(n, _)| *n).collect();
    presets.sort();
    assert_eq!(
        names, presets,
        "a file in experiments/ that no preset embeds"
    );
    for (name, text) in uibo_sim::presets::ALL {
        assert_eq!(std::fs::read_to_string(link.join(name)).unwrap(), text);
    }
}

#[test]
fn the_paper_sim_preset_is_the_default_configuration() {
    let parsed: uibo_sim::ExperimentConfig = toml::from_str(uibo_sim::presets::PAPER_SIM).unwrap();
    assert_eq!(parsed, uibo_sim::ExperimentConfig::default());
    for (name, text) in uibo_sim::presets::ALL {
        let config: uibo_sim::ExperimentConfig = toml::from_str(text).unwrap();
        config.check().unwrap_or_else(|e| panic!("{name}: {e}"));
    }
}
