//! ROS 2 bags: CDR messages ([`cdr`]) in MCAP storage ([`bag`]).

pub mod bag;
pub mod cdr;
