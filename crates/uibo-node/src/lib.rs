//! `uibo-node`: uibo on the robot. A ROS 2 node, on DDS in pure Rust, that feels the terrain
//! through the IMU, pairs each vibration estimate with the localisation's pose distribution,
//! maps roughness with the uncertain-input GP and sends the next goal (docs/node.md).

pub mod brain;
pub mod config;
pub mod dds;
pub mod error;
pub mod mission;
pub mod nav;
pub mod node;

pub use error::{NodeError, Result};
