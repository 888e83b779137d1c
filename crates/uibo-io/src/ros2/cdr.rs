//! CDR (XCDR1, the encoding ROS 2's rmw uses) for the three message types the field pipeline
//! reads: `sensor_msgs/msg/Imu`, `nav_msgs/msg/Odometry` and
//! `geometry_msgs/msg/PoseWithCovarianceStamped`.
//!
//! A serialised message starts with a 4-byte encapsulation header: a big-endian representation
//! id (`0x0000` CDR_BE, `0x0001` CDR_LE) and two option bytes. Every primitive of size `n` is
//! aligned to a multiple of `n` (at most 8) counted from the first byte *after* that header.
//! Strings are a `uint32` length that counts the terminating NUL, the bytes, then the NUL; fixed
//! arrays (`float64[9]`, `float64[36]`) have no length prefix.
//!
//! Decoding never panics: a truncated or garbled message is a [`CdrError`] naming the field.
//! Indexing and slicing are denied in this module (bytes are read with `get`).

#![deny(clippy::indexing_slicing)]

use thiserror::Error;

/// Why a CDR message could not be decoded.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
#[non_exhaustive]
pub enum CdrError {
    /// The message is shorter than its 4-byte encapsulation header.
    #[error("CDR message of {len} bytes has no 4-byte encapsulation header")]
    NoHeader {
        /// The message length.
        len: usize,
    },
    /// The representation id is not plain CDR (`0x0000` or `0x0001`).
    #[error(
        "unsupported CDR encapsulation id 0x{id:04x} (expected 0x0000 CDR_BE or 0x0001 CDR_LE)"
    )]
    Encapsulation {
        /// The representation id found.
        id: u16,
    },
    /// The message ends inside a field.
    #[error(
        "truncated CDR message: field {field} needs {needed} bytes at offset {offset}, {available} left"
    )]
    Truncated {
        /// The field being read.
        field: &'static str,
        /// Its offset after the encapsulation header (after alignment).
        offset: usize,
        /// Bytes the field needs.
        needed: usize,
        /// Bytes left in the message.
        available: usize,
    },
    /// A string's length is zero (there must be a NUL) or its last byte is not NUL.
    #[error("garbled CDR string {field}: {reason}")]
    BadString {
        /// The field being read.
        field: &'static str,
        /// What is wrong.
        reason: String,
    },
}

/// `builtin_interfaces/msg/Time`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Time {
    /// Seconds.
    pub sec: i32,
    /// Nanoseconds within the second.
    pub nanosec: u32,
}

impl Time {
    /// The time in seconds.
    pub fn seconds(self) -> f64 {
        f64::from(self.sec) + 1e-9 * f64::from(self.nanosec)
    }

    /// The time in nanoseconds (negative times saturate at 0).
    pub fn nanoseconds(self) -> u64 {
        let ns = i64::from(self.sec) * 1_000_000_000 + i64::from(self.nanosec);
        u64::try_from(ns).unwrap_or(0)
    }

    /// The time of `ns` nanoseconds (seconds saturate at `i32::MAX`).
    pub fn from_nanoseconds(ns: u64) -> Self {
        Time {
            sec: i32::try_from(ns / 1_000_000_000).unwrap_or(i32::MAX),
            nanosec: (ns % 1_000_000_000) as u32,
        }
    }
}

/// `std_msgs/msg/Header`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Header {
    /// Stamp.
    pub stamp: Time,
    /// Frame.
    pub frame_id: String,
}

/// `geometry_msgs/msg/Vector3` (also used for `Point`).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Vector3 {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}

/// `geometry_msgs/msg/Quaternion`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Quaternion {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
    /// w.
    pub w: f64,
}

impl Default for Quaternion {
    fn default() -> Self {
        Quaternion {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        }
    }
}

/// `sensor_msgs/msg/Imu`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Imu {
    /// Header.
    pub header: Header,
    /// Orientation.
    pub orientation: Quaternion,
    /// Row-major 3×3 orientation covariance.
    pub orientation_covariance: [f64; 9],
    /// Angular velocity (rad/s).
    pub angular_velocity: Vector3,
    /// Row-major 3×3 angular-velocity covariance.
    pub angular_velocity_covariance: [f64; 9],
    /// Linear acceleration (m/s²), gravity included.
    pub linear_acceleration: Vector3,
    /// Row-major 3×3 linear-acceleration covariance.
    pub linear_acceleration_covariance: [f64; 9],
}

/// `geometry_msgs/msg/Pose`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Pose {
    /// Position (`geometry_msgs/msg/Point`).
    pub position: Vector3,
    /// Orientation.
    pub orientation: Quaternion,
}

/// `geometry_msgs/msg/PoseWithCovariance`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseWithCovariance {
    /// Pose.
    pub pose: Pose,
    /// Row-major 6×6 covariance over (x, y, z, roll, pitch, yaw).
    pub covariance: [f64; 36],
}

impl Default for PoseWithCovariance {
    fn default() -> Self {
        PoseWithCovariance {
            pose: Pose::default(),
            covariance: [0.0; 36],
        }
    }
}

/// `geometry_msgs/msg/Twist`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Twist {
    /// Linear velocity.
    pub linear: Vector3,
    /// Angular velocity.
    pub angular: Vector3,
}

/// `geometry_msgs/msg/TwistWithCovariance`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TwistWithCovariance {
    /// Twist.
    pub twist: Twist,
    /// Row-major 6×6 covariance.
    pub covariance: [f64; 36],
}

impl Default for TwistWithCovariance {
    fn default() -> Self {
        TwistWithCovariance {
            twist: Twist::default(),
            covariance: [0.0; 36],
        }
    }
}

/// `nav_msgs/msg/Odometry`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Odometry {
    /// Header (frame of the pose).
    pub header: Header,
    /// Frame of the twist.
    pub child_frame_id: String,
    /// Pose estimate.
    pub pose: PoseWithCovariance,
    /// Velocity in the child frame.
    pub twist: TwistWithCovariance,
}

/// `geometry_msgs/msg/PoseWithCovarianceStamped`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PoseWithCovarianceStamped {
    /// Header.
    pub header: Header,
    /// Pose estimate.
    pub pose: PoseWithCovariance,
}

/// Byte order of a CDR message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Endianness {
    /// Big endian (encapsulation id `0x0000`).
    Big,
    /// Little endian (encapsulation id `0x0001`), what ROS 2 writes on x86 and ARM.
    Little,
}

/// A cursor over the body of a CDR message (after the encapsulation header).
#[derive(Debug)]
pub struct CdrReader<'a> {
    body: &'a [u8],
    pos: usize,
    endianness: Endianness,
}

impl<'a> CdrReader<'a> {
    /// Reads the encapsulation header of `message`.
    pub fn new(message: &'a [u8]) -> Result<Self, CdrError> {
        let Some((&[id_high, id_low, _, _], body)) = message.split_first_chunk::<4>() else {
            return Err(CdrError::NoHeader { len: message.len() });
        };
        let endianness = match u16::from_be_bytes([id_high, id_low]) {
            0x0000 => Endianness::Big,
            0x0001 => Endianness::Little,
            id => return Err(CdrError::Encapsulation { id }),
        };
        Ok(CdrReader {
            body,
            pos: 0,
            endianness,
        })
    }

    /// The byte order from the encapsulation header.
    pub fn endianness(&self) -> Endianness {
        self.endianness
    }

    /// `n` bytes of `field` after aligning to `align`.
    fn take<const N: usize>(
        &mut self,
        field: &'static str,
        align: usize,
    ) -> Result<[u8; N], CdrError> {
        let start = self.pos.next_multiple_of(align);
        let bytes = start
            .checked_add(N)
            .and_then(|end| self.body.get(start..end))
            .ok_or(CdrError::Truncated {
                field,
                offset: start,
                needed: N,
                available: self.body.len().saturating_sub(start),
            })?;
        let mut out = [0u8; N];
        out.copy_from_slice(bytes);
        self.pos = start + N;
        Ok(out)
    }

    /// A `uint32`.
    pub fn u32(&mut self, field: &'static str) -> Result<u32, CdrError> {
        let b = self.take::<4>(field, 4)?;
        Ok(match self.endianness {
            Endianness::Big => u32::from_be_bytes(b),
            Endianness::Little => u32::from_le_bytes(b),
        })
    }

    /// An `int32`.
    pub fn i32(&mut self, field: &'static str) -> Result<i32, CdrError> {
        let b = self.take::<4>(field, 4)?;
        Ok(match self.endianness {
            Endianness::Big => i32::from_be_bytes(b),
            Endianness::Little => i32::from_le_bytes(b),
        })
    }

    /// A `float64`.
    pub fn f64(&mut self, field: &'static str) -> Result<f64, CdrError> {
        let b = self.take::<8>(field, 8)?;
        Ok(match self.endianness {
            Endianness::Big => f64::from_be_bytes(b),
            Endianness::Little => f64::from_le_bytes(b),
        })
    }

    /// A `string`: `uint32` length (NUL included), bytes, NUL. Invalid UTF-8 is replaced.
    pub fn string(&mut self, field: &'static str) -> Result<String, CdrError> {
        let len = self.u32(field)? as usize;
        if len == 0 {
            return Err(CdrError::BadString {
                field,
                reason: "length 0 (a CDR string holds at least its NUL)".into(),
            });
        }
        let start = self.pos;
        let bytes = start
            .checked_add(len)
            .and_then(|end| self.body.get(start..end))
            .ok_or(CdrError::Truncated {
                field,
                offset: start,
                needed: len,
                available: self.body.len().saturating_sub(start),
            })?;
        let Some((&0, text)) = bytes.split_last() else {
            return Err(CdrError::BadString {
                field,
                reason: "missing terminating NUL".into(),
            });
        };
        self.pos = start + len;
        Ok(String::from_utf8_lossy(text).into_owned())
    }

    fn f64s<const N: usize>(&mut self, field: &'static str) -> Result<[f64; N], CdrError> {
        let mut out = [0.0; N];
        for v in out.iter_mut() {
            *v = self.f64(field)?;
        }
        Ok(out)
    }

    fn time(&mut self, field: &'static str) -> Result<Time, CdrError> {
        Ok(Time {
            sec: self.i32(field)?,
            nanosec: self.u32(field)?,
        })
    }

    fn header(&mut self) -> Result<Header, CdrError> {
        Ok(Header {
            stamp: self.time("header.stamp")?,
            frame_id: self.string("header.frame_id")?,
        })
    }

    fn vector3(&mut self, field: &'static str) -> Result<Vector3, CdrError> {
        Ok(Vector3 {
            x: self.f64(field)?,
            y: self.f64(field)?,
            z: self.f64(field)?,
        })
    }

    fn quaternion(&mut self, field: &'static str) -> Result<Quaternion, CdrError> {
        Ok(Quaternion {
            x: self.f64(field)?,
            y: self.f64(field)?,
            z: self.f64(field)?,
            w: self.f64(field)?,
        })
    }

    fn pose_with_covariance(&mut self) -> Result<PoseWithCovariance, CdrError> {
        Ok(PoseWithCovariance {
            pose: Pose {
                position: self.vector3("pose.pose.position")?,
                orientation: self.quaternion("pose.pose.orientation")?,
            },
            covariance: self.f64s("pose.covariance")?,
        })
    }
}

/// Decodes a `sensor_msgs/msg/Imu`.
pub fn decode_imu(message: &[u8]) -> Result<Imu, CdrError> {
    let mut r = CdrReader::new(message)?;
    Ok(Imu {
        header: r.header()?,
        orientation: r.quaternion("orientation")?,
        orientation_covariance: r.f64s("orientation_covariance")?,
        angular_velocity: r.vector3("angular_velocity")?,
        angular_velocity_covariance: r.f64s("angular_velocity_covariance")?,
        linear_acceleration: r.vector3("linear_acceleration")?,
        linear_acceleration_covariance: r.f64s("linear_acceleration_covariance")?,
    })
}

/// Decodes a `nav_msgs/msg/Odometry`.
pub fn decode_odometry(message: &[u8]) -> Result<Odometry, CdrError> {
    let mut r = CdrReader::new(message)?;
    Ok(Odometry {
        header: r.header()?,
        child_frame_id: r.string("child_frame_id")?,
        pose: r.pose_with_covariance()?,
        twist: TwistWithCovariance {
            twist: Twist {
                linear: r.vector3("twist.twist.linear")?,
                angular: r.vector3("twist.twist.angular")?,
            },
            covariance: r.f64s("twist.covariance")?,
        },
    })
}

/// Decodes a `geometry_msgs/msg/PoseWithCovarianceStamped`.
pub fn decode_pose_with_covariance_stamped(
    message: &[u8],
) -> Result<PoseWithCovarianceStamped, CdrError> {
    let mut r = CdrReader::new(message)?;
    Ok(PoseWithCovarianceStamped {
        header: r.header()?,
        pose: r.pose_with_covariance()?,
    })
}

/// Builds a CDR message: the encapsulation header, then aligned primitives.
#[derive(Debug)]
pub struct CdrWriter {
    buf: Vec<u8>,
    endianness: Endianness,
}

impl CdrWriter {
    /// A message in `endianness` (options bytes 0).
    pub fn new(endianness: Endianness) -> Self {
        let id = match endianness {
            Endianness::Big => 0u8,
            Endianness::Little => 1u8,
        };
        CdrWriter {
            buf: vec![0, id, 0, 0],
            endianness,
        }
    }

    /// The finished message.
    pub fn into_bytes(self) -> Vec<u8> {
        self.buf
    }

    fn align(&mut self, n: usize) {
        let body = self.buf.len() - 4;
        self.buf.resize(4 + body.next_multiple_of(n), 0);
    }

    /// A `uint32`.
    pub fn u32(&mut self, v: u32) {
        self.align(4);
        match self.endianness {
            Endianness::Big => self.buf.extend_from_slice(&v.to_be_bytes()),
            Endianness::Little => self.buf.extend_from_slice(&v.to_le_bytes()),
        }
    }

    /// An `int32`.
    pub fn i32(&mut self, v: i32) {
        self.align(4);
        match self.endianness {
            Endianness::Big => self.buf.extend_from_slice(&v.to_be_bytes()),
            Endianness::Little => self.buf.extend_from_slice(&v.to_le_bytes()),
        }
    }

    /// A `float64`.
    pub fn f64(&mut self, v: f64) {
        self.align(8);
        match self.endianness {
            Endianness::Big => self.buf.extend_from_slice(&v.to_be_bytes()),
            Endianness::Little => self.buf.extend_from_slice(&v.to_le_bytes()),
        }
    }

    /// A `string` (length with the NUL, bytes, NUL). Strings longer than `u32::MAX - 1` bytes
    /// are truncated.
    pub fn string(&mut self, s: &str) {
        let bytes = s.as_bytes();
        let bytes = bytes
            .get(..bytes.len().min(u32::MAX as usize - 1))
            .unwrap_or(bytes);
        self.u32(bytes.len() as u32 + 1);
        self.buf.extend_from_slice(bytes);
        self.buf.push(0);
    }

    /// A `float32`.
    pub fn f32(&mut self, v: f32) {
        self.align(4);
        match self.endianness {
            Endianness::Big => self.buf.extend_from_slice(&v.to_be_bytes()),
            Endianness::Little => self.buf.extend_from_slice(&v.to_le_bytes()),
        }
    }

    /// A `uint8` (also `int8`, `bool`, `byte`).
    pub fn u8(&mut self, v: u8) {
        self.buf.push(v);
    }

    /// A `sequence<uint8>` (or `int8`): the `uint32` length, then the bytes. Longer than
    /// `u32::MAX` bytes is truncated.
    pub fn bytes(&mut self, bytes: &[u8]) {
        let bytes = bytes
            .get(..bytes.len().min(u32::MAX as usize))
            .unwrap_or(bytes);
        self.u32(bytes.len() as u32);
        self.buf.extend_from_slice(bytes);
    }

    fn f64s(&mut self, values: &[f64]) {
        for v in values {
            self.f64(*v);
        }
    }

    fn header(&mut self, h: &Header) {
        self.i32(h.stamp.sec);
        self.u32(h.stamp.nanosec);
        self.string(&h.frame_id);
    }

    fn vector3(&mut self, v: &Vector3) {
        self.f64s(&[v.x, v.y, v.z]);
    }

    fn quaternion(&mut self, q: &Quaternion) {
        self.f64s(&[q.x, q.y, q.z, q.w]);
    }

    fn pose_with_covariance(&mut self, p: &PoseWithCovariance) {
        self.vector3(&p.pose.position);
        self.quaternion(&p.pose.orientation);
        self.f64s(&p.covariance);
    }
}

/// Encodes a `sensor_msgs/msg/Imu`.
pub fn encode_imu(m: &Imu, endianness: Endianness) -> Vec<u8> {
    let mut w = CdrWriter::new(endianness);
    w.header(&m.header);
    w.quaternion(&m.orientation);
    w.f64s(&m.orientation_covariance);
    w.vector3(&m.angular_velocity);
    w.f64s(&m.angular_velocity_covariance);
    w.vector3(&m.linear_acceleration);
    w.f64s(&m.linear_acceleration_covariance);
    w.into_bytes()
}

/// Encodes a `nav_msgs/msg/Odometry`.
pub fn encode_odometry(m: &Odometry, endianness: Endianness) -> Vec<u8> {
    let mut w = CdrWriter::new(endianness);
    w.header(&m.header);
    w.string(&m.child_frame_id);
    w.pose_with_covariance(&m.pose);
    w.vector3(&m.twist.twist.linear);
    w.vector3(&m.twist.twist.angular);
    w.f64s(&m.twist.covariance);
    w.into_bytes()
}

/// Encodes a `geometry_msgs/msg/PoseWithCovarianceStamped`.
pub fn encode_pose_with_covariance_stamped(
    m: &PoseWithCovarianceStamped,
    endianness: Endianness,
) -> Vec<u8> {
    let mut w = CdrWriter::new(endianness);
    w.header(&m.header);
    w.pose_with_covariance(&m.pose);
    w.into_bytes()
}

/// `geometry_msgs/msg/PoseStamped`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PoseStamped {
    /// Header.
    pub header: Header,
    /// Pose.
    pub pose: Pose,
}

/// `nav_msgs/msg/MapMetaData`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct MapMetaData {
    /// When the map was loaded.
    pub map_load_time: Time,
    /// Cell size (m).
    pub resolution: f32,
    /// Cells along x.
    pub width: u32,
    /// Cells along y.
    pub height: u32,
    /// The pose of cell (0, 0)'s corner in the frame.
    pub origin: Pose,
}

/// `nav_msgs/msg/OccupancyGrid`: row-major cells (x fastest), `-1` unknown, else `0..=100`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct OccupancyGrid {
    /// Header.
    pub header: Header,
    /// Geometry.
    pub info: MapMetaData,
    /// The cells.
    pub data: Vec<i8>,
}

/// Encodes a `geometry_msgs/msg/PoseStamped`.
pub fn encode_pose_stamped(m: &PoseStamped, endianness: Endianness) -> Vec<u8> {
    let mut w = CdrWriter::new(endianness);
    w.header(&m.header);
    w.vector3(&m.pose.position);
    w.quaternion(&m.pose.orientation);
    w.into_bytes()
}

/// Decodes a `geometry_msgs/msg/PoseStamped`.
pub fn decode_pose_stamped(message: &[u8]) -> Result<PoseStamped, CdrError> {
    let mut r = CdrReader::new(message)?;
    Ok(PoseStamped {
        header: r.header()?,
        pose: Pose {
            position: r.vector3("pose.position")?,
            orientation: r.quaternion("pose.orientation")?,
        },
    })
}

/// Encodes a `nav_msgs/msg/OccupancyGrid`.
pub fn encode_occupancy_grid(m: &OccupancyGrid, endianness: Endianness) -> Vec<u8> {
    let mut w = CdrWriter::new(endianness);
    w.header(&m.header);
    w.i32(m.info.map_load_time.sec);
    w.u32(m.info.map_load_time.nanosec);
    w.f32(m.info.resolution);
    w.u32(m.info.width);
    w.u32(m.info.height);
    w.vector3(&m.info.origin.position);
    w.quaternion(&m.info.origin.orientation);
    let data: Vec<u8> = m.data.iter().map(|&v| v as u8).collect();
    w.bytes(&data);
    w.into_bytes()
}

/// `nav2_msgs/msg/CostmapFilterInfo`: which mask a Nav2 costmap filter reads and how
/// (`type` 1 is the speed filter in percent: limit = `base + multiplier · mask value`).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct CostmapFilterInfo {
    /// Header.
    pub header: Header,
    /// Filter type (0 keep-out, 1 speed limit in percent, 2 absolute speed limit, 3 binary).
    pub filter_type: u8,
    /// The mask's topic.
    pub filter_mask_topic: String,
    /// Base of the linear map from mask values.
    pub base: f32,
    /// Multiplier of the linear map from mask values.
    pub multiplier: f32,
}

/// Encodes a `nav2_msgs/msg/CostmapFilterInfo`.
pub fn encode_costmap_filter_info(m: &CostmapFilterInfo, endianness: Endianness) -> Vec<u8> {
    let mut w = CdrWriter::new(endianness);
    w.header(&m.header);
    w.u8(m.filter_type);
    w.string(&m.filter_mask_topic);
    w.f32(m.base);
    w.f32(m.multiplier);
    w.into_bytes()
}

/// A `sensor_msgs/msg/PointCloud2` of one row whose points are FLOAT32 fields `names`, each
/// point `values.len() / names.len()` consecutive values (little-endian, dense).
pub fn encode_float_cloud(
    header: &Header,
    names: &[&str],
    values: &[f32],
    endianness: Endianness,
) -> Vec<u8> {
    let fields = names.len().max(1);
    let points = values.len() / fields;
    let mut w = CdrWriter::new(endianness);
    w.header(header);
    w.u32(1); // height
    w.u32(points as u32);
    w.u32(names.len() as u32);
    for (k, name) in names.iter().enumerate() {
        w.string(name);
        w.u32(4 * k as u32); // offset
        w.u8(7); // FLOAT32
        w.u32(1); // count
    }
    w.u8(u8::from(endianness == Endianness::Big));
    let step = 4 * names.len() as u32;
    w.u32(step);
    w.u32(step * points as u32);
    let mut data = Vec::with_capacity(values.len() * 4);
    for v in values.iter().take(points * fields) {
        match endianness {
            Endianness::Big => data.extend_from_slice(&v.to_be_bytes()),
            Endianness::Little => data.extend_from_slice(&v.to_le_bytes()),
        }
    }
    w.bytes(&data);
    w.u8(1); // is_dense
    w.into_bytes()
}

/// `diagnostic_msgs/msg/DiagnosticStatus`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct DiagnosticStatus {
    /// 0 OK, 1 WARN, 2 ERROR, 3 STALE.
    pub level: u8,
    /// What is reported on.
    pub name: String,
    /// A summary.
    pub message: String,
    /// The hardware (or node) id.
    pub hardware_id: String,
    /// Key-value pairs.
    pub values: Vec<(String, String)>,
}

/// Encodes a `diagnostic_msgs/msg/DiagnosticArray`.
pub fn encode_diagnostic_array(
    header: &Header,
    status: &[DiagnosticStatus],
    endianness: Endianness,
) -> Vec<u8> {
    let mut w = CdrWriter::new(endianness);
    w.header(header);
    w.u32(status.len() as u32);
    for s in status {
        w.u8(s.level);
        w.string(&s.name);
        w.string(&s.message);
        w.string(&s.hardware_id);
        w.u32(s.values.len() as u32);
        for (k, v) in &s.values {
            w.string(k);
            w.string(v);
        }
    }
    w.into_bytes()
}

/// Encodes a `std_msgs/msg/String`.
pub fn encode_string(data: &str, endianness: Endianness) -> Vec<u8> {
    let mut w = CdrWriter::new(endianness);
    w.string(data);
    w.into_bytes()
}

/// Decodes a `std_msgs/msg/String`.
pub fn decode_string(message: &[u8]) -> Result<String, CdrError> {
    CdrReader::new(message)?.string("data")
}

#[cfg(test)]
mod tests {
    #![allow(
        clippy::unwrap_used,
        clippy::expect_used,
        clippy::panic,
        clippy::indexing_slicing
    )]
    use super::*;

    fn imu() -> Imu {
        Imu {
            header: Header {
                stamp: Time {
                    sec: 12,
                    nanosec: 345_678_901,
                },
                frame_id: "imu_link".into(),
            },
            orientation: Quaternion {
                x: 0.1,
                y: -0.2,
                z: 0.3,
                w: 0.9,
            },
            orientation_covariance: std::array::from_fn(|i| i as f64 * 0.5),
            angular_velocity: Vector3 {
                x: 1.5,
                y: -2.5,
                z: 3.25,
            },
            angular_velocity_covariance: std::array::from_fn(|i| -(i as f64)),
            linear_acceleration: Vector3 {
                x: 0.01,
                y: 0.02,
                z: 9.9,
            },
            linear_acceleration_covariance: std::array::from_fn(|i| 100.0 + i as f64),
        }
    }

    fn odometry() -> Odometry {
        Odometry {
            header: Header {
                stamp: Time {
                    sec: -3,
                    nanosec: 7,
                },
                frame_id: "odom".into(),
            },
            child_frame_id: "base_link".into(),
            pose: PoseWithCovariance {
                pose: Pose {
                    position: Vector3 {
                        x: 4.0,
                        y: 5.0,
                        z: 6.0,
                    },
                    orientation: Quaternion::default(),
                },
                covariance: std::array::from_fn(|i| i as f64),
            },
            twist: TwistWithCovariance {
                twist: Twist {
                    linear: Vector3 {
                        x: 0.5,
                        y: 0.0,
                        z: 0.0,
                    },
                    angular: Vector3 {
                        x: 0.0,
                        y: 0.0,
                        z: 0.1,
                    },
                },
                covariance: std::array::from_fn(|i| 0.25 * i as f64),
            },
        }
    }

    fn pose_stamped() -> PoseWithCovarianceStamped {
        PoseWithCovarianceStamped {
            header: Header {
                stamp: Time { sec: 1, nanosec: 2 },
                frame_id: "map".into(),
            },
            pose: odometry().pose,
        }
    }

    #[test]
    fn every_message_round_trips_in_both_byte_orders() {
        for e in [Endianness::Little, Endianness::Big] {
            assert_eq!(decode_imu(&encode_imu(&imu(), e)).unwrap(), imu());
            assert_eq!(
                decode_odometry(&encode_odometry(&odometry(), e)).unwrap(),
                odometry()
            );
            assert_eq!(
                decode_pose_with_covariance_stamped(&encode_pose_with_covariance_stamped(
                    &pose_stamped(),
                    e
                ))
                .unwrap(),
                pose_stamped()
            );
        }
    }

    #[test]
    fn the_two_byte_orders_differ_only_in_the_header_and_byte_swaps() {
        let le = encode_odometry(&odometry(), Endianness::Little);
        let be = encode_odometry(&odometry(), Endianness::Big);
        assert_eq!(le.len(), be.len());
        assert_eq!(&le[..4], &[0, 1, 0, 0]);
        assert_eq!(&be[..4], &[0, 0, 0, 0]);
        assert_ne!(le, be);
    }

    /// A hand-built little-endian PoseWithCovarianceStamped: stamp (1, 2), frame "ab" (length 3
    /// with the NUL, so the body is at 4 + 4 + 4 + 3 = 15 bytes and the first float64 is padded
    /// to offset 16), position (1, 2, 3), identity orientation, covariance with 0.5 at [0] and
    /// 0.25 at [7] (the x-y row/column 1 entry).
    #[test]
    fn a_hand_built_little_endian_message_decodes_byte_exact() {
        let mut bytes = vec![0x00, 0x01, 0x00, 0x00];
        bytes.extend_from_slice(&1i32.to_le_bytes());
        bytes.extend_from_slice(&2u32.to_le_bytes());
        bytes.extend_from_slice(&3u32.to_le_bytes());
        bytes.extend_from_slice(b"ab\0");
        bytes.push(0); // padding to body offset 16
        for v in [1.0f64, 2.0, 3.0, 0.0, 0.0, 0.0, 1.0] {
            bytes.extend_from_slice(&v.to_le_bytes());
        }
        let mut cov = [0.0f64; 36];
        cov[0] = 0.5;
        cov[7] = 0.25;
        for v in cov {
            bytes.extend_from_slice(&v.to_le_bytes());
        }
        assert_eq!(bytes.len(), 4 + 16 + 7 * 8 + 36 * 8);
        let decoded = decode_pose_with_covariance_stamped(&bytes).unwrap();
        let expected = PoseWithCovarianceStamped {
            header: Header {
                stamp: Time { sec: 1, nanosec: 2 },
                frame_id: "ab".into(),
            },
            pose: PoseWithCovariance {
                pose: Pose {
                    position: Vector3 {
                        x: 1.0,
                        y: 2.0,
                        z: 3.0,
                    },
                    orientation: Quaternion::default(),
                },
                covariance: cov,
            },
        };
        assert_eq!(decoded, expected);
        assert_eq!(
            encode_pose_with_covariance_stamped(&expected, Endianness::Little),
            bytes
        );
    }

    #[test]
    fn every_truncation_of_a_valid_message_is_an_error_not_a_panic() {
        for e in [Endianness::Little, Endianness::Big] {
            let imu_bytes = encode_imu(&imu(), e);
            let odometry_bytes = encode_odometry(&odometry(), e);
            let pose_bytes = encode_pose_with_covariance_stamped(&pose_stamped(), e);
            for cut in 0..imu_bytes.len() {
                assert!(decode_imu(&imu_bytes[..cut]).is_err(), "imu cut at {cut}");
            }
            for cut in 0..odometry_bytes.len() {
                assert!(
                    decode_odometry(&odometry_bytes[..cut]).is_err(),
                    "odometry cut at {cut}"
                );
            }
            for cut in 0..pose_bytes.len() {
                assert!(
                    decode_pose_with_covariance_stamped(&pose_bytes[..cut]).is_err(),
                    "pose cut at {cut}"
                );
            }
        }
    }

    #[test]
    fn truncation_errors_name_the_field_and_garbage_never_panics() {
        let m = encode_imu(&imu(), Endianness::Little);
        let err = decode_imu(&m[..m.len() - 3]).unwrap_err();
        assert!(
            matches!(
                err,
                CdrError::Truncated {
                    field: "linear_acceleration_covariance",
                    ..
                }
            ),
            "{err}"
        );
        assert!(err.to_string().contains("linear_acceleration_covariance"));
        assert!(matches!(
            decode_imu(&[0, 1]),
            Err(CdrError::NoHeader { len: 2 })
        ));
        assert!(matches!(
            decode_imu(&[0, 7, 0, 0]),
            Err(CdrError::Encapsulation { id: 7 })
        ));
        // a string length pointing far past the end
        let mut bad = m.clone();
        bad[12..16].copy_from_slice(&u32::MAX.to_le_bytes());
        let err = decode_imu(&bad).unwrap_err();
        assert!(err.to_string().contains("header.frame_id"), "{err}");
        // pseudo-random garbage after a valid header
        let mut state = 0x2545_f491_4f6c_dd1du64;
        for len in 0..600 {
            let mut g = vec![0, 1, 0, 0];
            for _ in 0..len {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                g.push(state as u8);
            }
            let _ = decode_imu(&g);
            let _ = decode_odometry(&g);
            let _ = decode_pose_with_covariance_stamped(&g);
        }
    }
}
