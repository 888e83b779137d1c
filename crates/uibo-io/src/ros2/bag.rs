//! ROS 2 bags in MCAP storage: schemas with encoding `ros2msg` (the `.msg` text, dependencies
//! appended after `===…` separator lines), channels with message encoding `cdr`.
//!
//! [`read_bag`] streams the file with the `mcap` crate's incremental reader
//! ([`mcap::io::MessageReader`]): memory is bounded by the largest chunk, not by the number of
//! messages. Messages on the subscribed topics are decoded and handed to a callback in file
//! order; a message that does not decode is an error naming its topic and sequence, or, with
//! [`OnBadMessage::Skip`], counted and skipped. [`BagWriter`] writes bags the same way rosbag2
//! does (used by `uibo simulate-bag` and the tests).
//!
//! Indexing and slicing are denied in this module (bytes are read with `get`).

#![deny(clippy::indexing_slicing)]

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufReader, Read};
use std::path::{Path, PathBuf};

use crate::error::{Context as _, Error, Result};
use crate::mcap_check::RecordError;
use mcap::records::MessageHeader;
use mcap::sans_io::LinearReaderOptions;
use mcap::{Compression, WriteOptions, Writer};

use super::cdr::{self, Endianness, Imu, Odometry, PoseWithCovarianceStamped};
use crate::atomic::AtomicFile;

/// A message type the pipeline reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum MessageKind {
    /// `sensor_msgs/msg/Imu`.
    Imu,
    /// `nav_msgs/msg/Odometry`.
    Odometry,
    /// `geometry_msgs/msg/PoseWithCovarianceStamped`.
    PoseWithCovarianceStamped,
}

impl MessageKind {
    /// The ROS 2 type name, as in the schema name of a bag.
    pub fn type_name(self) -> &'static str {
        match self {
            MessageKind::Imu => "sensor_msgs/msg/Imu",
            MessageKind::Odometry => "nav_msgs/msg/Odometry",
            MessageKind::PoseWithCovarianceStamped => "geometry_msgs/msg/PoseWithCovarianceStamped",
        }
    }

    /// The `ros2msg` schema text: the type's `.msg` definition followed by those of its
    /// dependencies, each after a separator line and `MSG: <package>/<type>` (the layout rosbag2
    /// and `rosbags` write).
    pub fn definition(self) -> String {
        let deps: &[(&str, &str)] = match self {
            MessageKind::Imu => &[
                ("std_msgs/Header", HEADER),
                ("builtin_interfaces/Time", TIME),
                ("geometry_msgs/Quaternion", QUATERNION),
                ("geometry_msgs/Vector3", VECTOR3),
            ],
            MessageKind::Odometry => &[
                ("std_msgs/Header", HEADER),
                ("builtin_interfaces/Time", TIME),
                ("geometry_msgs/PoseWithCovariance", POSE_WITH_COVARIANCE),
                ("geometry_msgs/Pose", POSE),
                ("geometry_msgs/Point", POINT),
                ("geometry_msgs/Quaternion", QUATERNION),
                ("geometry_msgs/TwistWithCovariance", TWIST_WITH_COVARIANCE),
                ("geometry_msgs/Twist", TWIST),
                ("geometry_msgs/Vector3", VECTOR3),
            ],
            MessageKind::PoseWithCovarianceStamped => &[
                ("std_msgs/Header", HEADER),
                ("builtin_interfaces/Time", TIME),
                ("geometry_msgs/PoseWithCovariance", POSE_WITH_COVARIANCE),
                ("geometry_msgs/Pose", POSE),
                ("geometry_msgs/Point", POINT),
                ("geometry_msgs/Quaternion", QUATERNION),
            ],
        };
        let main = match self {
            MessageKind::Imu => IMU,
            MessageKind::Odometry => ODOMETRY,
            MessageKind::PoseWithCovarianceStamped => POSE_WITH_COVARIANCE_STAMPED,
        };
        let mut text = main.to_string();
        for (name, def) in deps {
            text.push_str(SEPARATOR);
            text.push_str("MSG: ");
            text.push_str(name);
            text.push('\n');
            text.push_str(def);
        }
        text
    }
}

const SEPARATOR: &str =
    "================================================================================\n";
const IMU: &str = "std_msgs/Header header\ngeometry_msgs/Quaternion orientation\nfloat64[9] orientation_covariance\ngeometry_msgs/Vector3 angular_velocity\nfloat64[9] angular_velocity_covariance\ngeometry_msgs/Vector3 linear_acceleration\nfloat64[9] linear_acceleration_covariance\n";
const ODOMETRY: &str = "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/PoseWithCovariance pose\ngeometry_msgs/TwistWithCovariance twist\n";
const POSE_WITH_COVARIANCE_STAMPED: &str =
    "std_msgs/Header header\ngeometry_msgs/PoseWithCovariance pose\n";
const HEADER: &str = "builtin_interfaces/Time stamp\nstring frame_id\n";
const TIME: &str = "int32 sec\nuint32 nanosec\n";
const QUATERNION: &str = "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n";
const VECTOR3: &str = "float64 x\nfloat64 y\nfloat64 z\n";
const POINT: &str = "float64 x\nfloat64 y\nfloat64 z\n";
const POSE: &str = "geometry_msgs/Point position\ngeometry_msgs/Quaternion orientation\n";
const POSE_WITH_COVARIANCE: &str = "geometry_msgs/Pose pose\nfloat64[36] covariance\n";
const TWIST: &str = "geometry_msgs/Vector3 linear\ngeometry_msgs/Vector3 angular\n";
const TWIST_WITH_COVARIANCE: &str = "geometry_msgs/Twist twist\nfloat64[36] covariance\n";

/// A decoded message.
#[derive(Debug, Clone, PartialEq)]
pub enum BagMessage {
    /// An IMU sample.
    Imu(Box<Imu>),
    /// An odometry estimate.
    Odometry(Box<Odometry>),
    /// A pose estimate.
    PoseWithCovarianceStamped(Box<PoseWithCovarianceStamped>),
}

/// One decoded message with where it came from.
#[derive(Debug, Clone, PartialEq)]
pub struct BagEvent<'a> {
    /// The topic.
    pub topic: &'a str,
    /// The MCAP message sequence number.
    pub sequence: u32,
    /// The MCAP log time (ns).
    pub log_time: u64,
    /// The message.
    pub message: BagMessage,
}

/// What to do with a message that does not decode or holds a non-finite value.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum OnBadMessage {
    /// Stop with an error naming the topic and sequence.
    #[default]
    Error,
    /// Count it and go on.
    Skip,
}

/// Per-topic counts of a read.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct BagStats {
    /// Messages decoded per subscribed topic.
    pub decoded: BTreeMap<String, u64>,
    /// Messages skipped because they did not decode, per subscribed topic.
    pub skipped: BTreeMap<String, u64>,
    /// Messages on other topics.
    pub ignored: u64,
}

fn decode(kind: MessageKind, data: &[u8]) -> std::result::Result<BagMessage, String> {
    let message = match kind {
        MessageKind::Imu => {
            BagMessage::Imu(Box::new(cdr::decode_imu(data).map_err(|e| e.to_string())?))
        }
        MessageKind::Odometry => BagMessage::Odometry(Box::new(
            cdr::decode_odometry(data).map_err(|e| e.to_string())?,
        )),
        MessageKind::PoseWithCovarianceStamped => BagMessage::PoseWithCovarianceStamped(Box::new(
            cdr::decode_pose_with_covariance_stamped(data).map_err(|e| e.to_string())?,
        )),
    };
    check_finite(&message)?;
    Ok(message)
}

/// The fields the field pipeline reads must be finite: a NaN or inf there is a bad message
/// (named by topic and sequence, or skipped with [`OnBadMessage::Skip`]), not a NaN that
/// surfaces later in the GPs.
fn check_finite(message: &BagMessage) -> std::result::Result<(), String> {
    fn pose(p: &cdr::PoseWithCovariance, fields: &mut Vec<(&'static str, f64)>) {
        let q = &p.pose.position;
        fields.extend([("pose.position.x", q.x), ("pose.position.y", q.y)]);
        fields.extend([
            ("pose.covariance[0] (xx)", p.covariance[0]),
            ("pose.covariance[1] (xy)", p.covariance[1]),
            ("pose.covariance[7] (yy)", p.covariance[7]),
        ]);
    }
    let mut fields: Vec<(&'static str, f64)> = Vec::new();
    match message {
        BagMessage::Imu(m) => fields.push(("linear_acceleration.z", m.linear_acceleration.z)),
        BagMessage::Odometry(m) => {
            pose(&m.pose, &mut fields);
            let l = &m.twist.twist.linear;
            fields.extend([("twist.linear.x", l.x), ("twist.linear.y", l.y)]);
        }
        BagMessage::PoseWithCovarianceStamped(m) => pose(&m.pose, &mut fields),
    }
    match fields.iter().find(|(_, v)| !v.is_finite()) {
        Some((name, v)) => Err(format!("{name} is {v}")),
        None => Ok(()),
    }
}

/// Streams the messages of the subscribed `topics` (topic → expected type) from the bag at
/// `path` to `handle`, in file order.
///
/// Errors if the file is not a readable MCAP, a subscribed topic has a schema of another type
/// or a message encoding other than `cdr`, a subscribed topic never appears, a message does not
/// decode (unless `on_bad` is [`OnBadMessage::Skip`]), or `handle` errors.
pub fn read_bag(
    path: &Path,
    topics: &BTreeMap<String, MessageKind>,
    on_bad: OnBadMessage,
    handle: impl FnMut(BagEvent<'_>) -> Result<()>,
) -> Result<BagStats> {
    if path.is_dir() {
        return Err(Error::IsADirectory {
            path: path.to_path_buf(),
            expected: "an MCAP bag file",
        });
    }
    let file = File::open(path).io_context("cannot open bag", path)?;
    let size = file
        .metadata()
        .io_context("cannot read the size of bag", path)?
        .len();
    read_bag_from(
        BufReader::with_capacity(1 << 16, file),
        size,
        path,
        topics,
        on_bad,
        handle,
    )
}

/// Records up to this long are accepted whatever the file size (a record inside a compressed
/// chunk can be longer than the whole file: an occupancy grid of unknown cells compresses a
/// thousandfold).
pub const MIN_RECORD_LIMIT: u64 = 256 << 20;

/// [`read_bag`] on any byte stream of `size` bytes; `path` only names the source in errors.
///
/// A record longer than both `size` and [`MIN_RECORD_LIMIT`] is an error: the streaming reader
/// sizes its buffer from a record's length before reading it, so a garbled length (a 1 TiB
/// record in a 1 kB file) would otherwise abort the process on a failed allocation.
pub fn read_bag_from(
    source: impl Read,
    size: u64,
    path: &Path,
    topics: &BTreeMap<String, MessageKind>,
    on_bad: OnBadMessage,
    mut handle: impl FnMut(BagEvent<'_>) -> Result<()>,
) -> Result<BagStats> {
    let limit = usize::try_from(size.max(MIN_RECORD_LIMIT)).unwrap_or(usize::MAX);
    let options = LinearReaderOptions::default().with_record_length_limit(limit);
    let reader = crate::mcap_check::CheckedMessages::new(FramingGuard::new(source), options);
    let mut stats = BagStats::default();
    // channel id → (kind), checked once per channel
    let mut checked: BTreeMap<u16, Option<MessageKind>> = BTreeMap::new();
    let mut seen = std::collections::BTreeSet::new();
    for message in reader {
        let message = message.map_err(|e| bag_read_error(path, e))?;
        let channel = &message.channel;
        let kind = match checked.get(&channel.id) {
            Some(kind) => *kind,
            None => {
                seen.insert(format!("{} ({})", channel.topic, schema_name(channel)));
                let kind = match topics.get(&channel.topic) {
                    None => None,
                    Some(&kind) => {
                        check_channel(channel, kind)
                            .map_err(|m| Error::malformed(path, None, m))?;
                        Some(kind)
                    }
                };
                checked.insert(channel.id, kind);
                kind
            }
        };
        let Some(kind) = kind else {
            stats.ignored += 1;
            continue;
        };
        match decode(kind, &message.data) {
            Ok(decoded) => {
                *stats.decoded.entry(channel.topic.clone()).or_default() += 1;
                handle(BagEvent {
                    topic: &channel.topic,
                    sequence: message.sequence,
                    log_time: message.log_time,
                    message: decoded,
                })?;
            }
            Err(e) => match on_bad {
                OnBadMessage::Error => {
                    return Err(Error::Message {
                        path: path.to_path_buf(),
                        topic: channel.topic.clone(),
                        sequence: message.sequence,
                        message: format!(
                            "(log time {} ns) is not a valid {}: {e}",
                            message.log_time,
                            kind.type_name()
                        ),
                    });
                }
                OnBadMessage::Skip => {
                    *stats.skipped.entry(channel.topic.clone()).or_default() += 1;
                }
            },
        }
    }
    for topic in topics.keys() {
        if !stats.decoded.contains_key(topic) && !stats.skipped.contains_key(topic) {
            let present: Vec<String> = seen.into_iter().collect();
            return Err(Error::invalid(format!(
                "topic {topic} has no messages in bag {}; topics with messages: {}",
                path.display(),
                if present.is_empty() {
                    "none".to_string()
                } else {
                    present.join(", ")
                }
            )));
        }
    }
    Ok(stats)
}

/// What [`FramingGuard`] is reading.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Frame {
    /// The 8-byte leading magic.
    Magic,
    /// A top-level record's opcode and length.
    Record,
    /// The fixed 32 bytes of a chunk header (times, sizes, CRC, compression length).
    ChunkHead,
    /// The compressed size of an uncompressed chunk.
    ChunkSize,
    /// An opcode and length inside an uncompressed chunk.
    Inner,
    /// After the footer (or a framing the `mcap` reader will reject itself): unchecked.
    Pass,
}

const OPCODE_CHUNK: u8 = 0x06;
const OPCODE_FOOTER: u8 = 0x02;
/// Opcode and length of a record.
const RECORD_HEAD: usize = 9;
/// Start time, end time, uncompressed size, uncompressed CRC, compression length.
const CHUNK_HEAD: usize = 32;

/// Checks the framing of the records inside uncompressed chunks as the bytes stream past, and
/// stops the stream (an [`std::io::ErrorKind::InvalidData`] error naming the offsets) before
/// the `mcap` reader sees a record that overruns its chunk: `mcap` 0.26 subtracts the record
/// length from the chunk's remaining size unchecked, which panics in debug builds (overflow)
/// and runs past the chunk in release builds. Everything else is left to `mcap`'s own checks.
struct FramingGuard<R> {
    inner: R,
    /// Stream offset of the next byte read from `inner`.
    offset: u64,
    frame: Frame,
    /// The bytes of the piece being gathered (`frame` says how many it needs).
    piece: Vec<u8>,
    /// Stream offset of the first byte of `piece`.
    piece_start: u64,
    /// Bytes to pass unchecked before the next piece.
    skip: u64,
    /// Stream offset of the current chunk record.
    chunk_start: u64,
    /// Bytes of the current chunk record after the piece being read.
    chunk_left: u64,
    /// Bytes of the current uncompressed chunk's record area not yet framed.
    records_left: u64,
    /// The error, once found; every later read returns it again.
    failed: Option<String>,
}

impl<R: Read> FramingGuard<R> {
    fn new(inner: R) -> Self {
        FramingGuard {
            inner,
            offset: 0,
            frame: Frame::Magic,
            piece: Vec::with_capacity(CHUNK_HEAD),
            piece_start: 0,
            skip: 0,
            chunk_start: 0,
            chunk_left: 0,
            records_left: 0,
            failed: None,
        }
    }

    fn piece_len(&self) -> usize {
        match self.frame {
            Frame::Magic => 8,
            Frame::Record | Frame::Inner => RECORD_HEAD,
            Frame::ChunkHead => CHUNK_HEAD,
            Frame::ChunkSize => 8,
            Frame::Pass => 0,
        }
    }

    /// Leaves the current chunk: skip what is left of it, then a top-level record.
    fn end_chunk(&mut self) {
        self.skip = self.skip.saturating_add(self.chunk_left);
        self.chunk_left = 0;
        self.frame = Frame::Record;
    }

    /// Takes in a complete piece.
    fn handle_piece(&mut self) -> Result<(), (u64, String)> {
        let word = |bytes: &[u8], at: usize| -> u64 {
            bytes
                .get(at..at + 8)
                .and_then(|b| <[u8; 8]>::try_from(b).ok())
                .map_or(0, u64::from_le_bytes)
        };
        match self.frame {
            Frame::Magic => self.frame = Frame::Record,
            Frame::Record => {
                let opcode = self.piece.first().copied().unwrap_or(0);
                let len = word(&self.piece, 1);
                match opcode {
                    OPCODE_FOOTER => self.frame = Frame::Pass,
                    OPCODE_CHUNK if len >= CHUNK_HEAD as u64 => {
                        self.chunk_start = self.piece_start;
                        self.chunk_left = len - CHUNK_HEAD as u64;
                        self.frame = Frame::ChunkHead;
                    }
                    _ => self.skip = len,
                }
            }
            Frame::ChunkHead => {
                let compression_len = self
                    .piece
                    .get(28..32)
                    .and_then(|b| <[u8; 4]>::try_from(b).ok())
                    .map_or(0, u32::from_le_bytes);
                if compression_len == 0 && self.chunk_left >= 8 {
                    self.chunk_left -= 8;
                    self.frame = Frame::ChunkSize;
                } else {
                    // compressed (records framed after decompression) or malformed (left to mcap)
                    self.end_chunk();
                }
            }
            Frame::ChunkSize => {
                let size = word(&self.piece, 0);
                if size > self.chunk_left {
                    self.end_chunk();
                } else {
                    self.records_left = size;
                    self.chunk_left -= size;
                    self.next_inner();
                }
            }
            Frame::Inner => {
                let opcode = self.piece.first().copied().unwrap_or(0);
                let len = word(&self.piece, 1);
                let area = self.records_left - RECORD_HEAD as u64;
                if len > area {
                    return Err((
                        self.piece_start,
                        format!(
                            "the chunk at byte {} holds a record at byte {} (opcode {opcode:#04x}) \
                             of {len} bytes, but only {area} bytes of the chunk are left",
                            self.chunk_start, self.piece_start
                        ),
                    ));
                }
                self.records_left = area - len;
                self.skip = len;
                self.next_inner();
            }
            Frame::Pass => {}
        }
        Ok(())
    }

    /// After a record of an uncompressed chunk: the next one, or the end of the chunk.
    fn next_inner(&mut self) {
        if self.records_left == 0 {
            self.end_chunk();
        } else {
            self.frame = Frame::Inner;
        }
    }

    /// Frames `bytes`, which start at stream offset `self.offset`; on an error, the offset of
    /// the first byte the `mcap` reader must not see.
    fn scan(&mut self, bytes: &[u8]) -> Result<(), (u64, String)> {
        let mut i = 0usize;
        while i < bytes.len() && self.frame != Frame::Pass {
            if self.skip > 0 {
                let k = usize::try_from(self.skip)
                    .unwrap_or(usize::MAX)
                    .min(bytes.len() - i);
                self.skip -= k as u64;
                i += k;
                continue;
            }
            if self.piece.is_empty() {
                self.piece_start = self.offset + i as u64;
                if self.frame == Frame::Inner && self.records_left < RECORD_HEAD as u64 {
                    return Err((
                        self.piece_start,
                        format!(
                            "the chunk at byte {} ends {} bytes into a record header at byte {}",
                            self.chunk_start, self.records_left, self.piece_start
                        ),
                    ));
                }
            }
            let want = self.piece_len() - self.piece.len();
            let k = want.min(bytes.len() - i);
            self.piece.extend(bytes.iter().skip(i).take(k));
            i += k;
            if self.piece.len() == self.piece_len() {
                self.handle_piece()?;
                self.piece.clear();
            }
        }
        Ok(())
    }
}

impl<R: Read> Read for FramingGuard<R> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let invalid = |m: &str| std::io::Error::new(std::io::ErrorKind::InvalidData, m.to_string());
        if let Some(message) = &self.failed {
            return Err(invalid(message));
        }
        let n = self.inner.read(buf)?;
        let read = buf.get(..n).unwrap_or_default();
        match self.scan(read) {
            Ok(()) => {
                self.offset += n as u64;
                Ok(n)
            }
            Err((at, message)) => {
                let keep = usize::try_from(at.saturating_sub(self.offset))
                    .unwrap_or(usize::MAX)
                    .min(n);
                self.offset += keep as u64;
                let error = invalid(&message);
                self.failed = Some(message);
                if keep == 0 { Err(error) } else { Ok(keep) }
            }
        }
    }
}

fn schema_name(channel: &mcap::Channel<'_>) -> String {
    channel
        .schema
        .as_ref()
        .map_or_else(|| "no schema".to_string(), |s| s.name.clone())
}

fn check_channel(
    channel: &mcap::Channel<'_>,
    kind: MessageKind,
) -> std::result::Result<(), String> {
    if channel.message_encoding != "cdr" {
        return Err(format!(
            "topic {} has message encoding {:?}, expected \"cdr\"",
            channel.topic, channel.message_encoding
        ));
    }
    if let Some(schema) = &channel.schema
        && schema.name != kind.type_name()
    {
        return Err(format!(
            "topic {} has type {}, expected {}",
            channel.topic,
            schema.name,
            kind.type_name()
        ));
    }
    Ok(())
}

/// A failed read of the bag at `path`: [`Error::Io`] when the file system failed, else
/// [`Error::Malformed`] (the framing guard reports bad framing as `InvalidData`).
fn bag_read_error(path: &Path, error: RecordError) -> Error {
    match error {
        RecordError::Io(e) | RecordError::Mcap(mcap::McapError::Io(e))
            if e.kind() != std::io::ErrorKind::InvalidData =>
        {
            Error::io("cannot read MCAP bag", path, e)
        }
        other => Error::malformed(path, None, format!("cannot read MCAP bag: {other}")),
    }
}

/// Writes a ROS 2 bag in MCAP storage (profile `ros2`, zstd chunks, `ros2msg` schemas, `cdr`
/// messages). Call [`finish`](Self::finish) and check its result.
pub struct BagWriter {
    path: PathBuf,
    writer: Writer<AtomicFile>,
    sequences: BTreeMap<u16, u32>,
}

impl std::fmt::Debug for BagWriter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("BagWriter")
            .field("path", &self.path)
            .finish_non_exhaustive()
    }
}

impl BagWriter {
    /// Starts the file at `path`, atomically: it appears, complete, when
    /// [`finish`](Self::finish) succeeds.
    pub fn create(path: &Path) -> Result<Self> {
        let file = AtomicFile::create(path)?;
        let writer = WriteOptions::new()
            .compression(Some(Compression::Zstd))
            .compression_threads(0)
            .profile("ros2")
            .library(format!("uibo {}", env!("CARGO_PKG_VERSION")))
            .create(file)
            .map_err(|source| Error::Mcap {
                context: format!("cannot start MCAP file {}", path.display()),
                source,
            })?;
        Ok(BagWriter {
            path: path.to_path_buf(),
            writer,
            sequences: BTreeMap::new(),
        })
    }

    /// Adds a topic of `kind` (with its `.msg` schema); returns its channel id.
    pub fn add_topic(&mut self, topic: &str, kind: MessageKind) -> Result<u16> {
        let mcap_error = |source| Error::Mcap {
            context: format!("cannot add topic {topic} to {}", self.path.display()),
            source,
        };
        let schema = self
            .writer
            .add_schema(kind.type_name(), "ros2msg", kind.definition().as_bytes())
            .map_err(mcap_error)?;
        let mut metadata = BTreeMap::new();
        metadata.insert("offered_qos_profiles".to_string(), String::new());
        let id = self
            .writer
            .add_channel(schema, topic, "cdr", &metadata)
            .map_err(mcap_error)?;
        self.sequences.insert(id, 0);
        Ok(id)
    }

    /// Writes a CDR message on `channel` at `log_time` (ns).
    pub fn write(&mut self, channel: u16, log_time: u64, data: &[u8]) -> Result<()> {
        let sequence = self.sequences.entry(channel).or_default();
        *sequence = sequence.wrapping_add(1);
        let header = MessageHeader {
            channel_id: channel,
            sequence: *sequence,
            log_time,
            publish_time: log_time,
        };
        self.writer
            .write_to_known_channel(&header, data)
            .map_err(|source| Error::Mcap {
                context: format!("cannot write to {}", self.path.display()),
                source,
            })
    }

    /// Writes an IMU message (little endian) stamped at its header time.
    pub fn write_imu(&mut self, channel: u16, m: &Imu) -> Result<()> {
        self.write(
            channel,
            m.header.stamp.nanoseconds(),
            &cdr::encode_imu(m, Endianness::Little),
        )
    }

    /// Writes an odometry message (little endian) stamped at its header time.
    pub fn write_odometry(&mut self, channel: u16, m: &Odometry) -> Result<()> {
        self.write(
            channel,
            m.header.stamp.nanoseconds(),
            &cdr::encode_odometry(m, Endianness::Little),
        )
    }

    /// Finishes the file (explicit `finish()`, flush, fsync and rename into place).
    pub fn finish(mut self) -> Result<()> {
        self.writer.finish().map_err(|source| Error::Mcap {
            context: format!("cannot finish {}", self.path.display()),
            source,
        })?;
        self.writer
            .into_inner()
            .commit()
            .map_err(|e| e.context(format!("cannot finish {}", self.path.display())))
    }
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
    use crate::ros2::cdr::{Header, Time, Vector3};

    fn imu_at(k: u32, z: f64) -> Imu {
        Imu {
            header: Header {
                stamp: Time {
                    sec: 0,
                    nanosec: k * 5_000_000,
                },
                frame_id: "imu".into(),
            },
            linear_acceleration: Vector3 { x: 0.0, y: 0.0, z },
            ..Imu::default()
        }
    }

    fn write_small_bag(path: &Path, garble: Option<u32>) {
        let mut w = BagWriter::create(path).unwrap();
        let imu = w.add_topic("/imu", MessageKind::Imu).unwrap();
        let odom = w.add_topic("/odom", MessageKind::Odometry).unwrap();
        let other = w.add_topic("/other", MessageKind::Odometry).unwrap();
        for k in 0..10 {
            let m = imu_at(k, 9.8 + f64::from(k));
            if garble == Some(k) {
                let bytes = cdr::encode_imu(&m, Endianness::Little);
                w.write(imu, m.header.stamp.nanoseconds(), &bytes[..bytes.len() - 1])
                    .unwrap();
            } else {
                w.write_imu(imu, &m).unwrap();
            }
            if k % 5 == 0 {
                w.write_odometry(odom, &Odometry::default()).unwrap();
                w.write_odometry(other, &Odometry::default()).unwrap();
            }
        }
        w.finish().unwrap();
    }

    fn topics() -> BTreeMap<String, MessageKind> {
        [
            ("/imu".to_string(), MessageKind::Imu),
            ("/odom".to_string(), MessageKind::Odometry),
        ]
        .into_iter()
        .collect()
    }

    #[test]
    fn a_written_bag_reads_back_in_order_with_other_topics_ignored() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("b.mcap");
        write_small_bag(&path, None);
        let mut zs = Vec::new();
        let mut odoms = 0;
        let stats = read_bag(&path, &topics(), OnBadMessage::Error, |e| {
            match e.message {
                BagMessage::Imu(m) => zs.push(m.linear_acceleration.z),
                BagMessage::Odometry(_) => odoms += 1,
                BagMessage::PoseWithCovarianceStamped(_) => panic!("not subscribed"),
            }
            Ok(())
        })
        .unwrap();
        assert_eq!(zs, (0..10).map(|k| 9.8 + f64::from(k)).collect::<Vec<_>>());
        assert_eq!(odoms, 2);
        assert_eq!(stats.decoded["/imu"], 10);
        assert_eq!(stats.ignored, 2);
    }

    #[test]
    fn a_garbled_message_names_topic_and_sequence_or_is_skipped_and_counted() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("b.mcap");
        write_small_bag(&path, Some(3));
        let err = read_bag(&path, &topics(), OnBadMessage::Error, |_| Ok(())).unwrap_err();
        let text = err.chain();
        // sequences start at 1, so the fourth IMU message is sequence 4
        assert!(text.contains("topic /imu sequence 4"), "{text}");
        assert!(text.contains("linear_acceleration_covariance"), "{text}");
        let stats = read_bag(&path, &topics(), OnBadMessage::Skip, |_| Ok(())).unwrap();
        assert_eq!(stats.skipped["/imu"], 1);
        assert_eq!(stats.decoded["/imu"], 9);
    }

    #[test]
    fn a_non_finite_reading_names_topic_sequence_and_field_or_is_skipped_and_counted() {
        let dir = tempfile::tempdir().unwrap();
        for (bad, field) in [
            (f64::NAN, "linear_acceleration.z is NaN"),
            (f64::INFINITY, "linear_acceleration.z is inf"),
        ] {
            let path = dir.path().join("nan.mcap");
            let mut w = BagWriter::create(&path).unwrap();
            let imu = w.add_topic("/imu", MessageKind::Imu).unwrap();
            let odom = w.add_topic("/odom", MessageKind::Odometry).unwrap();
            for k in 0..4 {
                w.write_imu(imu, &imu_at(k, if k == 2 { bad } else { 9.8 }))
                    .unwrap();
            }
            let mut o = Odometry::default();
            w.write_odometry(odom, &o).unwrap();
            o.pose.covariance[7] = f64::NAN;
            w.write_odometry(odom, &o).unwrap();
            w.finish().unwrap();
            let err = read_bag(&path, &topics(), OnBadMessage::Error, |_| Ok(())).unwrap_err();
            let text = err.chain();
            assert!(
                text.contains("topic /imu sequence 3") && text.contains(field),
                "{text}"
            );
            let stats = read_bag(&path, &topics(), OnBadMessage::Skip, |_| Ok(())).unwrap();
            assert_eq!(stats.skipped["/imu"], 1);
            assert_eq!(stats.skipped["/odom"], 1);
            assert_eq!((stats.decoded["/imu"], stats.decoded["/odom"]), (3, 1));
            let only_odom: BTreeMap<String, MessageKind> =
                [("/odom".to_string(), MessageKind::Odometry)].into();
            let err = read_bag(&path, &only_odom, OnBadMessage::Error, |_| Ok(())).unwrap_err();
            let text = err.chain();
            assert!(
                text.contains("topic /odom sequence 2") && text.contains("(yy) is NaN"),
                "{text}"
            );
        }
    }

    #[test]
    fn a_wrong_type_or_missing_topic_is_an_error() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("b.mcap");
        write_small_bag(&path, None);
        let mut wrong = topics();
        wrong.insert("/odom".into(), MessageKind::PoseWithCovarianceStamped);
        let err = read_bag(&path, &wrong, OnBadMessage::Error, |_| Ok(())).unwrap_err();
        assert!(err.to_string().contains("nav_msgs/msg/Odometry"), "{err}");
        let mut missing = topics();
        missing.insert("/pose".into(), MessageKind::PoseWithCovarianceStamped);
        let err = read_bag(&path, &missing, OnBadMessage::Error, |_| Ok(())).unwrap_err();
        assert!(err.to_string().contains("/pose"), "{err}");
        assert!(
            err.to_string().contains("/other (nav_msgs/msg/Odometry)"),
            "{err}"
        );
        let truncated = dir.path().join("t.mcap");
        let bytes = std::fs::read(&path).unwrap();
        std::fs::write(&truncated, &bytes[..bytes.len() / 2]).unwrap();
        assert!(read_bag(&truncated, &topics(), OnBadMessage::Error, |_| Ok(())).is_err());
    }
}
