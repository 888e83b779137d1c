//! The three CDR decoders (`sensor_msgs/Imu`, `nav_msgs/Odometry`,
//! `geometry_msgs/PoseWithCovarianceStamped`). Whatever decodes must re-encode to a message
//! that decodes to the same value.
#![no_main]

use libfuzzer_sys::fuzz_target;
use uibo_io::ros2::cdr;

fuzz_target!(|data: &[u8]| {
    let endianness = match data.get(1) {
        Some(0) => cdr::Endianness::Big,
        _ => cdr::Endianness::Little,
    };
    if let Ok(m) = cdr::decode_imu(data) {
        let again = cdr::encode_imu(&m, endianness);
        assert_eq!(
            cdr::encode_imu(&cdr::decode_imu(&again).unwrap(), endianness),
            again
        );
    }
    if let Ok(m) = cdr::decode_odometry(data) {
        let again = cdr::encode_odometry(&m, endianness);
        assert_eq!(
            cdr::encode_odometry(&cdr::decode_odometry(&again).unwrap(), endianness),
            again
        );
    }
    if let Ok(m) = cdr::decode_pose_with_covariance_stamped(data) {
        let again = cdr::encode_pose_with_covariance_stamped(&m, endianness);
        let back = cdr::decode_pose_with_covariance_stamped(&again).unwrap();
        assert_eq!(
            cdr::encode_pose_with_covariance_stamped(&back, endianness),
            again
        );
    }
});
