//! The experiment files shipped with uibo, as TOML text. They live in this crate
//! (`crates/uibo-sim/experiments/`, which the repository's `experiments/` links to), so every
//! package that embeds one builds from its own files. Parse them with `uibo_io::config::parse`
//! (or any TOML reader into [`crate::ExperimentConfig`]).

/// `paper-sim.toml`: the paper's simulation protocol (Table 1), the default of `uibo run`;
/// equal to [`crate::ExperimentConfig::default`].
pub const PAPER_SIM: &str = include_str!("../experiments/paper-sim.toml");

/// `gps-degraded.toml`: two GPS-denied zones, observations along the path (docs/method.md §6.2).
pub const GPS_DEGRADED: &str = include_str!("../experiments/gps-degraded.toml");

/// `gps-canyon.toml`: a second GPS-denied layout (a band across the field and a strip along its
/// top) for the localisation-aware methods (docs/method.md §9).
pub const GPS_CANYON: &str = include_str!("../experiments/gps-canyon.toml");

/// `field-bag.toml`: the field-scale scenario `uibo simulate-bag` records by default.
pub const FIELD_BAG: &str = include_str!("../experiments/field-bag.toml");

/// Every preset as `(file name, text)`.
pub const ALL: [(&str, &str); 4] = [
    ("paper-sim.toml", PAPER_SIM),
    ("gps-degraded.toml", GPS_DEGRADED),
    ("gps-canyon.toml", GPS_CANYON),
    ("field-bag.toml", FIELD_BAG),
];
