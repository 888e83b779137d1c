//! uibo's files, shared by the `uibo` command, the Python package and robot-side programs:
//! the experiment configuration ([`config`]), results folders with their shards and merge
//! ([`run`], [`results`]), atomic files ([`atomic`]), one MCAP file per trial for Foxglove
//! ([`mcap_out`]), ROS 2 CDR messages and MCAP bags ([`ros2`]), the field pipeline's file side
//! ([`replay`], [`simulate_bag`]) and [`inspect`].
//!
//! No command-line types and no printing: every entry point takes an options struct of its own
//! and reports progress through a callback. Every error is an [`Error`], which says what it
//! concerns (path, key, topic and sequence) and keeps its cause as its source.

pub mod atomic;
pub mod config;
pub mod error;
pub mod inspect;
pub mod live;
pub mod mcap_check;
pub mod mcap_out;
pub mod replay;
pub mod results;
pub mod ros2;
pub mod run;
pub mod session;
pub mod simulate_bag;

pub use error::{Error, Result};
