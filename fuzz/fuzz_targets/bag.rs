//! The streaming ROS 2 bag reader of `uibo replay` (MCAP through `mcap::io::MessageReader`,
//! then the CDR decoders), with the IMU and either pose type subscribed, both bad-message
//! policies.
#![no_main]

use std::collections::BTreeMap;
use std::io::Cursor;
use std::path::Path;

use libfuzzer_sys::fuzz_target;
use uibo_io::ros2::bag::{MessageKind, OnBadMessage, read_bag_from};

fuzz_target!(|data: &[u8]| {
    for pose in [
        MessageKind::Odometry,
        MessageKind::PoseWithCovarianceStamped,
    ] {
        let topics: BTreeMap<String, MessageKind> = [
            ("/imu".to_string(), MessageKind::Imu),
            ("/odom".to_string(), pose),
        ]
        .into_iter()
        .collect();
        for on_bad in [OnBadMessage::Error, OnBadMessage::Skip] {
            let _ = read_bag_from(
                Cursor::new(data),
                data.len() as u64,
                Path::new("fuzz.mcap"),
                &topics,
                on_bad,
                |_| Ok(()),
            );
        }
    }
});
