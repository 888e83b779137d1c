//! The `uibo` command-line tool as a library: configuration files, the experiment runner with
//! its CSV and MCAP outputs, the summary table and the figures. The binary (`src/main.rs`) only parses
//! arguments and maps errors to exit codes.

pub mod cli;
pub mod config_io;
pub mod inspect;
pub mod mcap_out;
pub mod output;
pub mod plot;
pub mod replay;
pub mod ros2;
pub mod run;
pub mod simulate_bag;
pub mod table;
