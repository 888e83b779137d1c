//! Property-based fuzzing of every parser of untrusted input, on stable Rust (issue #9).
//!
//! Arbitrary bytes, and valid samples mutated by bit flips, byte and word overwrites,
//! truncations, deletions and splices, go into the TOML config loader, the three CDR decoders,
//! the streaming bag reader, `uibo inspect`, and the CSV readers (validation, summary,
//! iterations). Each must return `Ok` or an error — never panic, never abort. Errors must name
//! the source they came from where the API takes one.
//!
//! This is the bounded run CI does (a few seconds in the debug test profile). Raise the case
//! count with `PROPTEST_CASES=100000 cargo test -p uibo-io --test fuzz_parsers --release`;
//! the coverage-guided campaign is in `fuzz/` (see `docs/fuzzing.md`).

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::collections::BTreeMap;
use std::io::Cursor;
use std::path::Path;
use std::sync::OnceLock;

use mcap::records::MessageHeader;
use mcap::{Compression, WriteOptions};
use proptest::prelude::*;
use proptest::sample::Index;
use uibo_io::config as config_io;
use uibo_io::inspect::inspect_bytes;
use uibo_io::replay::read_validation_from;
use uibo_io::ros2::bag::{BagWriter, MessageKind, OnBadMessage, read_bag_from};
use uibo_io::ros2::cdr::{
    self, Endianness, Header, Imu, Odometry, PoseWithCovariance, PoseWithCovarianceStamped,
    Quaternion, Time, Vector3,
};

/// Cases per property: `PROPTEST_CASES` if set, else `default` (small, for CI).
fn config(default: u32) -> ProptestConfig {
    let cases = std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default);
    ProptestConfig {
        cases,
        max_shrink_iters: 2048,
        ..ProptestConfig::default()
    }
}

// ---------------------------------------------------------------------------------------------
// Mutations of a valid sample

/// Values that break length and count fields.
const WORDS: [u64; 10] = [
    0,
    1,
    0x7f,
    0xff,
    0xffff,
    0x7fff_ffff,
    0xffff_ffff,
    0x1_0000_0000,
    0x7fff_ffff_ffff_ffff,
    u64::MAX,
];

#[derive(Debug, Clone)]
enum Mutation {
    /// Flip one bit.
    Flip(Index, u8),
    /// Overwrite one byte.
    Byte(Index, u8),
    /// Overwrite a little- or big-endian 4- or 8-byte word with a boundary value.
    Word(Index, usize, bool, bool),
    /// Cut the input here.
    Truncate(Index),
    /// Delete up to 64 bytes.
    Delete(Index, usize),
    /// Insert random bytes.
    Insert(Index, Vec<u8>),
    /// Copy a piece of the input (up to 256 bytes) to another place: repeated records, records
    /// out of order.
    Splice(Index, Index, usize),
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        3 => (any::<Index>(), 0u8..8).prop_map(|(i, b)| Mutation::Flip(i, b)),
        2 => (any::<Index>(), any::<u8>()).prop_map(|(i, b)| Mutation::Byte(i, b)),
        3 => (any::<Index>(), 0..WORDS.len(), any::<bool>(), any::<bool>())
            .prop_map(|(i, w, wide, le)| Mutation::Word(i, w, wide, le)),
        1 => any::<Index>().prop_map(Mutation::Truncate),
        1 => (any::<Index>(), 1usize..64).prop_map(|(i, n)| Mutation::Delete(i, n)),
        1 => (any::<Index>(), prop::collection::vec(any::<u8>(), 1..32))
            .prop_map(|(i, b)| Mutation::Insert(i, b)),
        1 => (any::<Index>(), any::<Index>(), 1usize..256)
            .prop_map(|(a, b, n)| Mutation::Splice(a, b, n)),
    ]
}

fn mutations() -> impl Strategy<Value = Vec<Mutation>> {
    prop::collection::vec(mutation(), 1..6)
}

fn mutate(sample: &[u8], mutations: &[Mutation]) -> Vec<u8> {
    let mut b = sample.to_vec();
    for m in mutations {
        if b.is_empty() {
            break;
        }
        let n = b.len();
        match m {
            Mutation::Flip(i, bit) => b[i.index(n)] ^= 1 << bit,
            Mutation::Byte(i, v) => b[i.index(n)] = *v,
            Mutation::Word(i, w, wide, le) => {
                let v = WORDS[*w];
                let bytes: Vec<u8> = match (wide, le) {
                    (true, true) => v.to_le_bytes().to_vec(),
                    (true, false) => v.to_be_bytes().to_vec(),
                    (false, true) => (v as u32).to_le_bytes().to_vec(),
                    (false, false) => (v as u32).to_be_bytes().to_vec(),
                };
                let at = i.index(n);
                for (k, byte) in bytes.into_iter().enumerate() {
                    if let Some(slot) = b.get_mut(at + k) {
                        *slot = byte;
                    }
                }
            }
            Mutation::Truncate(i) => b.truncate(i.index(n)),
            Mutation::Delete(i, len) => {
                let at = i.index(n);
                b.drain(at..(at + len).min(n));
            }
            Mutation::Insert(i, bytes) => {
                let at = i.index(n + 1);
                b.splice(at..at, bytes.iter().copied());
            }
            Mutation::Splice(from, to, len) => {
                let from = from.index(n);
                let piece: Vec<u8> = b[from..(from + len).min(n)].to_vec();
                let to = to.index(n + 1);
                b.splice(to..to, piece);
            }
        }
    }
    b
}

// ---------------------------------------------------------------------------------------------
// (a) TOML configuration

const CONFIGS: [&str; 3] = [
    config_io::DEFAULT_CONFIG,
    uibo_sim::presets::GPS_DEGRADED,
    uibo_sim::presets::FIELD_BAG,
];

/// Parses as `fuzz.toml` and validates; a parse error must name the origin.
fn check_config(text: &str) {
    match config_io::parse(text, "fuzz.toml") {
        Ok(c) => {
            let _ = c.domain();
            let _ = c.localisation_model();
            let _ = config_io::to_toml(&c);
            let _ = c.check();
        }
        Err(e) => {
            let message = e.chain();
            assert!(message.contains("fuzz.toml"), "{message}");
        }
    }
}

/// Every key of the configuration, as `(table, key)`.
const KEYS: &[(&str, &str)] = &[
    ("", "seed"),
    ("", "trials"),
    ("", "iterations"),
    ("", "methods"),
    ("", "unknown"),
    ("domain", "lower"),
    ("domain", "upper"),
    ("terrain", "kind"),
    ("terrain", "lengthscale"),
    ("terrain", "signal_std"),
    ("terrain", "mean"),
    ("terrain", "centres"),
    ("noise", "execution_std"),
    ("noise", "localisation_std"),
    ("noise", "observation_std"),
    ("noise", "query_std"),
    ("localisation", "kind"),
    ("localisation", "gps_std"),
    ("localisation", "growth_per_metre"),
    ("localisation", "step"),
    ("localisation", "zones"),
    ("localisation", "constant_variance"),
    ("planner", "kappa"),
    ("planner", "gamma"),
    ("planner", "hyperparameters"),
    ("planner", "relearn_every"),
    ("planner", "lengthscale"),
    ("planner", "signal_std"),
    ("planner", "noise_std"),
    ("planner", "mean"),
    ("planner", "unscented_k"),
    ("observations", "mode"),
    ("observations", "spacing"),
    ("observations", "imu"),
    ("observations", "speed"),
    ("observations", "imu_rate_hz"),
    ("observations", "window"),
    ("metrics", "grid"),
    ("nonsense", "key"),
];

/// TOML values of every type, with the boundary cases of each.
fn toml_value() -> impl Strategy<Value = String> {
    let leaf = prop_oneof![
        any::<i64>().prop_map(|v| v.to_string()),
        prop::sample::select(vec![
            "0",
            "-1",
            "1",
            "2",
            "-0.0",
            "0.0",
            "1e-320",
            "1e308",
            "-1e308",
            "nan",
            "+nan",
            "-nan",
            "inf",
            "-inf",
            "true",
            "false",
            "\"\"",
            "\"rkhs\"",
            "\"gps-denied\"",
            "\"path\"",
            "\"learnt\"",
            "\"bo-ducb\"",
            "\"uibo-es\"",
            "\"x\"",
            "1979-05-27",
            "18446744073709551615",
            "9223372036854775807",
            "-9223372036854775808",
            "0x10",
        ])
        .prop_map(String::from),
        any::<f64>().prop_map(|v| format!("{v:?}")),
        "[a-z\\-]{0,12}".prop_map(|s| format!("{s:?}")),
    ];
    leaf.prop_recursive(2, 16, 4, |inner| {
        prop_oneof![
            prop::collection::vec(inner.clone(), 0..4).prop_map(|v| format!("[{}]", v.join(", "))),
            prop::collection::vec(("[a-z]{1,6}", inner), 0..3).prop_map(|kv| {
                let fields: Vec<String> =
                    kv.into_iter().map(|(k, v)| format!("{k} = {v}")).collect();
                format!("{{ {} }}", fields.join(", "))
            }),
        ]
    })
}

proptest! {
    #![proptest_config(config(1000))]

    #[test]
    fn config_arbitrary_bytes(bytes in prop::collection::vec(any::<u8>(), 0..512)) {
        check_config(&String::from_utf8_lossy(&bytes));
    }

    #[test]
    fn config_mutated_samples(which in 0..CONFIGS.len(), m in mutations()) {
        let bytes = mutate(CONFIGS[which].as_bytes(), &m);
        check_config(&String::from_utf8_lossy(&bytes));
    }

    #[test]
    fn config_every_key_with_values_of_every_type(
        entries in prop::collection::vec((0..KEYS.len(), toml_value()), 1..8)
    ) {
        let mut by_table: BTreeMap<&str, Vec<String>> = BTreeMap::new();
        for (k, v) in &entries {
            let (table, key) = KEYS[*k];
            by_table.entry(table).or_default().push(format!("{key} = {v}"));
        }
        let mut text = String::new();
        for (table, lines) in by_table {
            if !table.is_empty() {
                text.push_str(&format!("[{table}]\n"));
            }
            for l in lines {
                text.push_str(&l);
                text.push('\n');
            }
        }
        check_config(&text);
    }

    /// `uibo run --set KEY=VALUE`: dotted keys (known, unknown, malformed) with values of
    /// every type; errors name the assignment.
    #[test]
    fn config_set_assignments(
        key in prop_oneof![
            (0..KEYS.len()).prop_map(|k| match KEYS[k] {
                ("", key) => key.to_string(),
                (table, key) => format!("{table}.{key}"),
            }),
            "[a-z_.]{0,20}",
            ".{0,12}",
        ],
        value in prop_oneof![toml_value(), ".{0,16}"],
        separator in prop::sample::select(vec!["=", " = ", "==", ""]),
    ) {
        let base = config_io::parse(config_io::DEFAULT_CONFIG, "default").unwrap();
        let assignment = format!("{key}{separator}{value}");
        if let Err(e) = config_io::apply_set(&base, &assignment) {
            let message = e.chain();
            prop_assert!(message.contains("--set"), "{}", message);
        }
    }

    #[test]
    fn config_validation_errors_name_a_key(
        entries in prop::collection::vec((0..KEYS.len(), toml_value()), 1..4)
    ) {
        // A valid file with values replaced, key by key, through the dotted override.
        let mut text = String::new();
        let mut tables: BTreeMap<&str, Vec<String>> = BTreeMap::new();
        for (k, v) in &entries {
            let (table, key) = KEYS[*k];
            tables.entry(table).or_default().push(format!("{key} = {v}"));
        }
        for (table, lines) in &tables {
            if !table.is_empty() {
                text.push_str(&format!("[{table}]\n"));
            }
            for l in lines {
                text.push_str(l);
                text.push('\n');
            }
        }
        if let Ok(c) = config_io::parse(&text, "fuzz.toml")
            && let Err(e) = c.validate()
        {
            let message = e.to_string();
            prop_assert!(message.starts_with("invalid config value "), "{}", message);
        }
    }
}

// ---------------------------------------------------------------------------------------------
// (b) CDR decoders

fn decode_all(bytes: &[u8]) {
    let _ = cdr::decode_imu(bytes);
    let _ = cdr::decode_odometry(bytes);
    let _ = cdr::decode_pose_with_covariance_stamped(bytes);
    if let Ok(r) = cdr::CdrReader::new(bytes) {
        let _ = r.endianness();
    }
}

fn vector3() -> impl Strategy<Value = Vector3> {
    (any::<f64>(), any::<f64>(), any::<f64>()).prop_map(|(x, y, z)| Vector3 { x, y, z })
}

fn quaternion() -> impl Strategy<Value = Quaternion> {
    (any::<f64>(), any::<f64>(), any::<f64>(), any::<f64>()).prop_map(|(x, y, z, w)| Quaternion {
        x,
        y,
        z,
        w,
    })
}

fn header() -> impl Strategy<Value = Header> {
    (any::<i32>(), any::<u32>(), ".{0,12}").prop_map(|(sec, nanosec, frame_id)| Header {
        stamp: Time { sec, nanosec },
        frame_id,
    })
}

fn covariance36() -> impl Strategy<Value = [f64; 36]> {
    prop::array::uniform32(any::<f64>()).prop_flat_map(|head| {
        prop::array::uniform4(any::<f64>()).prop_map(move |tail| {
            let mut c = [0.0; 36];
            c[..32].copy_from_slice(&head);
            c[32..].copy_from_slice(&tail);
            c
        })
    })
}

fn pose_with_covariance() -> impl Strategy<Value = PoseWithCovariance> {
    (vector3(), quaternion(), covariance36()).prop_map(|(position, orientation, covariance)| {
        PoseWithCovariance {
            pose: cdr::Pose {
                position,
                orientation,
            },
            covariance,
        }
    })
}

fn imu() -> impl Strategy<Value = Imu> {
    (
        header(),
        quaternion(),
        prop::array::uniform9(any::<f64>()),
        vector3(),
        prop::array::uniform9(any::<f64>()),
        vector3(),
        prop::array::uniform9(any::<f64>()),
    )
        .prop_map(|(header, orientation, oc, av, avc, la, lac)| Imu {
            header,
            orientation,
            orientation_covariance: oc,
            angular_velocity: av,
            angular_velocity_covariance: avc,
            linear_acceleration: la,
            linear_acceleration_covariance: lac,
        })
}

fn odometry() -> impl Strategy<Value = Odometry> {
    (
        header(),
        ".{0,12}",
        pose_with_covariance(),
        vector3(),
        vector3(),
        covariance36(),
    )
        .prop_map(|(header, child, pose, linear, angular, tc)| Odometry {
            header,
            child_frame_id: child,
            pose,
            twist: cdr::TwistWithCovariance {
                twist: cdr::Twist { linear, angular },
                covariance: tc,
            },
        })
}

fn endianness() -> impl Strategy<Value = Endianness> {
    prop_oneof![Just(Endianness::Little), Just(Endianness::Big)]
}

/// The encoded bytes of one message of each type.
fn encoded() -> impl Strategy<Value = Vec<u8>> {
    prop_oneof![
        (imu(), endianness()).prop_map(|(m, e)| cdr::encode_imu(&m, e)),
        (odometry(), endianness()).prop_map(|(m, e)| cdr::encode_odometry(&m, e)),
        (header(), pose_with_covariance(), endianness()).prop_map(|(header, pose, e)| {
            cdr::encode_pose_with_covariance_stamped(&PoseWithCovarianceStamped { header, pose }, e)
        }),
    ]
}

proptest! {
    #![proptest_config(config(2000))]

    #[test]
    fn cdr_arbitrary_bytes(bytes in prop::collection::vec(any::<u8>(), 0..700)) {
        decode_all(&bytes);
    }

    #[test]
    fn cdr_arbitrary_bytes_after_a_valid_header(
        big in any::<bool>(),
        bytes in prop::collection::vec(any::<u8>(), 0..700),
    ) {
        let mut m = vec![0, u8::from(!big), 0, 0];
        m.extend_from_slice(&bytes);
        decode_all(&m);
    }

    #[test]
    fn cdr_mutated_messages(message in encoded(), m in mutations()) {
        decode_all(&mutate(&message, &m));
    }

    /// Whatever decodes re-encodes to the same bytes up to the point the decoder read (NaN
    /// payloads included), so the decoder reads what the encoder writes.
    #[test]
    fn cdr_messages_round_trip_bit_for_bit(m in imu(), o in odometry(), e in endianness()) {
        let bytes = cdr::encode_imu(&m, e);
        prop_assert_eq!(cdr::encode_imu(&cdr::decode_imu(&bytes).unwrap(), e), bytes);
        let bytes = cdr::encode_odometry(&o, e);
        prop_assert_eq!(cdr::encode_odometry(&cdr::decode_odometry(&bytes).unwrap(), e), bytes);
    }
}

// ---------------------------------------------------------------------------------------------
// (c) MCAP bags: the streaming reader of `uibo replay` and `uibo inspect`

fn sample_imu(k: u32) -> Imu {
    Imu {
        header: Header {
            stamp: Time {
                sec: 1,
                nanosec: k * 5_000_000,
            },
            frame_id: "imu_link".into(),
        },
        linear_acceleration: Vector3 {
            x: 0.0,
            y: 0.0,
            z: 9.8 + 0.1 * f64::from(k),
        },
        ..Imu::default()
    }
}

fn sample_odometry(k: u32) -> Odometry {
    let mut o = Odometry::default();
    o.header.stamp = Time {
        sec: 1,
        nanosec: k * 20_000_000,
    };
    o.header.frame_id = "odom".into();
    o.pose.pose.position.x = 0.01 * f64::from(k);
    o.twist.twist.linear.x = 0.5;
    o
}

/// Writes the sample messages to an MCAP writer: /imu, /odom, /pose and an ignored /other.
fn write_sample<W: std::io::Write + std::io::Seek>(w: &mut mcap::Writer<W>) {
    let channel = |w: &mut mcap::Writer<W>, topic: &str, kind: MessageKind| {
        let schema = w
            .add_schema(kind.type_name(), "ros2msg", kind.definition().as_bytes())
            .unwrap();
        w.add_channel(schema, topic, "cdr", &BTreeMap::new())
            .unwrap()
    };
    let imu = channel(w, "/imu", MessageKind::Imu);
    let odom = channel(w, "/odom", MessageKind::Odometry);
    let pose = channel(w, "/pose", MessageKind::PoseWithCovarianceStamped);
    let other = channel(w, "/other", MessageKind::Imu);
    for k in 0..8u32 {
        let t = 1_000_000_000 + u64::from(k) * 5_000_000;
        let header = |channel_id, sequence| MessageHeader {
            channel_id,
            sequence,
            log_time: t,
            publish_time: t,
        };
        let m = sample_imu(k);
        w.write_to_known_channel(&header(imu, k), &cdr::encode_imu(&m, Endianness::Little))
            .unwrap();
        if k % 2 == 0 {
            let o = sample_odometry(k);
            w.write_to_known_channel(&header(odom, k), &cdr::encode_odometry(&o, Endianness::Big))
                .unwrap();
            let p = PoseWithCovarianceStamped {
                header: o.header.clone(),
                pose: o.pose,
            };
            w.write_to_known_channel(
                &header(pose, k),
                &cdr::encode_pose_with_covariance_stamped(&p, Endianness::Little),
            )
            .unwrap();
            w.write_to_known_channel(&header(other, k), &cdr::encode_imu(&m, Endianness::Little))
                .unwrap();
        }
    }
    w.write_metadata(&mcap::records::Metadata {
        name: "m".into(),
        metadata: [("k".to_string(), "v".to_string())].into_iter().collect(),
    })
    .unwrap();
}

fn mcap_bytes(options: WriteOptions) -> Vec<u8> {
    let mut w = options
        .profile("ros2")
        .create(Cursor::new(Vec::new()))
        .unwrap();
    write_sample(&mut w);
    w.finish().unwrap();
    w.into_inner().into_inner()
}

/// Valid bags: rosbag2-like (zstd chunks, via [`BagWriter`]), uncompressed chunks, lz4 chunks,
/// and no chunks at all.
fn bags() -> &'static [Vec<u8>] {
    static BAGS: OnceLock<Vec<Vec<u8>>> = OnceLock::new();
    BAGS.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("b.mcap");
        let mut w = BagWriter::create(&path).unwrap();
        let imu = w.add_topic("/imu", MessageKind::Imu).unwrap();
        let odom = w.add_topic("/odom", MessageKind::Odometry).unwrap();
        for k in 0..6 {
            w.write_imu(imu, &sample_imu(k)).unwrap();
            w.write_odometry(odom, &sample_odometry(k)).unwrap();
        }
        w.finish().unwrap();
        vec![
            std::fs::read(&path).unwrap(),
            mcap_bytes(WriteOptions::new().compression(None)),
            mcap_bytes(WriteOptions::new().compression(Some(Compression::Lz4))),
            mcap_bytes(WriteOptions::new().use_chunks(false)),
        ]
    })
}

fn topic_sets() -> [BTreeMap<String, MessageKind>; 3] {
    let set = |pairs: &[(&str, MessageKind)]| {
        pairs
            .iter()
            .map(|(t, k)| (t.to_string(), *k))
            .collect::<BTreeMap<_, _>>()
    };
    [
        set(&[("/imu", MessageKind::Imu), ("/odom", MessageKind::Odometry)]),
        set(&[
            ("/imu", MessageKind::Imu),
            ("/pose", MessageKind::PoseWithCovarianceStamped),
        ]),
        // a wrong type on purpose
        set(&[("/imu", MessageKind::Odometry)]),
    ]
}

/// The bag through the streaming reader with each topic set and both bad-message policies, and
/// through `inspect`; errors from `inspect` name the file.
fn check_bag(bytes: &[u8]) {
    let path = Path::new("fuzz.mcap");
    for topics in topic_sets() {
        for on_bad in [OnBadMessage::Error, OnBadMessage::Skip] {
            let mut n = 0u64;
            let _ = read_bag_from(
                Cursor::new(bytes),
                bytes.len() as u64,
                path,
                &topics,
                on_bad,
                |_| {
                    n += 1;
                    Ok(())
                },
            );
        }
    }
    let mut out = Vec::new();
    if let Err(e) = inspect_bytes(bytes, path, &mut out) {
        let message = e.chain();
        assert!(message.contains("fuzz.mcap"), "{message}");
    }
}

#[test]
fn the_valid_bags_read_and_inspect_cleanly() {
    for bytes in bags() {
        let mut n = 0;
        let stats = read_bag_from(
            Cursor::new(bytes),
            bytes.len() as u64,
            Path::new("b.mcap"),
            &topic_sets()[0],
            OnBadMessage::Error,
            |_| {
                n += 1;
                Ok(())
            },
        )
        .unwrap();
        assert!(n >= 10, "{stats:?}");
        inspect_bytes(bytes, Path::new("b.mcap"), &mut Vec::new()).unwrap();
    }
}

proptest! {
    #![proptest_config(config(600))]

    #[test]
    fn bag_arbitrary_bytes(bytes in prop::collection::vec(any::<u8>(), 0..1024)) {
        check_bag(&bytes);
    }

    #[test]
    fn bag_arbitrary_bytes_between_the_magics(bytes in prop::collection::vec(any::<u8>(), 0..1024)) {
        let magic = b"\x89MCAP0\r\n";
        let mut b = magic.to_vec();
        b.extend_from_slice(&bytes);
        b.extend_from_slice(magic);
        check_bag(&b);
    }

    #[test]
    fn bag_mutated_samples(which in 0..4usize, m in mutations()) {
        check_bag(&mutate(&bags()[which], &m));
    }
}

// ---------------------------------------------------------------------------------------------
// (d) CSV files: validation (`uibo replay --validation`), summary (`uibo table`) and
// iterations (`uibo plot`)

const VALIDATION: &str = "x,y,vibration\n0.1,0.2,3.0\n0.5, 0.5 ,2.5\n1e1,-2,0\n";

/// Reads as `fuzz.csv`: errors name the file; what is accepted is finite and consistent.
fn check_validation(bytes: &[u8]) {
    match read_validation_from(bytes, Path::new("fuzz.csv")) {
        Ok((points, values)) => {
            assert_eq!(points.nrows(), values.len());
            assert_eq!(points.ncols(), 2);
            assert!(!values.is_empty());
            assert!(points.iter().chain(&values).all(|v| v.is_finite()));
        }
        Err(e) => {
            let message = e.chain();
            assert!(message.contains("fuzz.csv"), "{message}");
        }
    }
}

fn csv_cell() -> impl Strategy<Value = String> {
    prop_oneof![
        any::<f64>().prop_map(|v| v.to_string()),
        prop::sample::select(vec![
            "",
            " ",
            "0",
            "-0",
            "1.5",
            " 2 ",
            "nan",
            "NaN",
            "inf",
            "-inf",
            "infinity",
            "1e999",
            "-1e999",
            "0x10",
            "1,5",
            "\"3\"",
            "\"4,5\"",
            "\"",
            "abc",
            "x",
            "y",
            "vibration",
            "\u{feff}x",
            "1e-400",
            "+7",
        ])
        .prop_map(String::from),
        "[ -~]{0,6}",
    ]
}

fn csv_table() -> impl Strategy<Value = String> {
    let header = prop::sample::subsequence(vec!["x", "y", "vibration", "t", "x"], 0..=5)
        .prop_shuffle()
        .prop_map(|h| h.join(","));
    let row = prop::collection::vec(csv_cell(), 0..5).prop_map(|r| r.join(","));
    let newline = prop::sample::select(vec!["\n", "\r\n", "\r"]);
    (header, prop::collection::vec(row, 0..6), newline).prop_map(|(h, rows, nl)| {
        let mut s = h;
        for r in rows {
            s.push_str(nl);
            s.push_str(&r);
        }
        s
    })
}

fn write_and_read_table_files(bytes: &[u8]) {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("summary.csv"), bytes).unwrap();
    if let Err(e) = uibo_io::results::read_summary(dir.path()) {
        let message = e.chain();
        assert!(message.contains("summary.csv"), "{message}");
    }
    let path = dir.path().join("iterations.csv");
    std::fs::write(&path, bytes).unwrap();
    for dim in [1, 2] {
        if let Err(e) = uibo_io::results::read_iterations(&path, dim) {
            let message = e.chain();
            assert!(message.contains("iterations.csv"), "{message}");
        }
    }
}

proptest! {
    #![proptest_config(config(1000))]

    #[test]
    fn validation_csv_arbitrary_bytes(bytes in prop::collection::vec(any::<u8>(), 0..256)) {
        check_validation(&bytes);
    }

    #[test]
    fn validation_csv_mutated_sample(m in mutations()) {
        check_validation(&mutate(VALIDATION.as_bytes(), &m));
    }

    #[test]
    fn validation_csv_generated_tables(table in csv_table()) {
        check_validation(table.as_bytes());
    }
}

/// A valid summary.csv and iterations.csv (2-D), from the headers `uibo run` writes.
fn table_samples() -> [String; 2] {
    let summary = uibo_io::results::SUMMARY_HEADER.join(",");
    let values = vec!["0.5"; uibo_io::results::SUMMARY_HEADER.len() - 2].join(",");
    let header = uibo_io::results::iterations_header(2).join(",");
    let width = uibo_io::results::iterations_header(2).len();
    let row = |t: usize| {
        let mut cells = vec!["bo-ducb".to_string(), "0".into(), t.to_string()];
        cells.extend((3..width).map(|k| format!("0.{k}")));
        cells.join(",")
    };
    [
        format!("{summary}\nbo-ducb,3,{values}\nuibo-es,3,{values}\n"),
        format!("{header}\n{}\n{}\n", row(0), row(1)),
    ]
}

proptest! {
    #![proptest_config(config(64))]

    #[test]
    fn summary_and_iterations_csv_mutated_samples(which in 0..2usize, m in mutations()) {
        write_and_read_table_files(&mutate(table_samples()[which].as_bytes(), &m));
    }

    #[test]
    fn summary_and_iterations_csv_arbitrary_and_generated(
        bytes in prop::collection::vec(any::<u8>(), 0..256),
        table in csv_table(),
    ) {
        write_and_read_table_files(&bytes);
        write_and_read_table_files(table.as_bytes());
    }
}

// ---------------------------------------------------------------------------------------------
// Seeds for the cargo-fuzz targets

/// Writes the valid samples above as seed inputs of the cargo-fuzz targets:
/// `UIBO_FUZZ_SEEDS=fuzz/seeds cargo test -p uibo-io --test fuzz_parsers -- --ignored`.
#[test]
#[ignore = "writes the seed corpus of fuzz/ when UIBO_FUZZ_SEEDS is set"]
fn write_fuzz_seeds() {
    let Some(root) = std::env::var_os("UIBO_FUZZ_SEEDS") else {
        return;
    };
    let root = Path::new(&root);
    let write = |target: &str, name: &str, bytes: &[u8]| {
        let dir = root.join(target);
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join(name), bytes).unwrap();
    };
    for (name, text) in ["paper-sim", "gps-degraded", "field-bag"]
        .iter()
        .zip(CONFIGS)
    {
        write("config", &format!("{name}.toml"), text.as_bytes());
    }
    for e in [Endianness::Little, Endianness::Big] {
        let tag = match e {
            Endianness::Little => "le",
            Endianness::Big => "be",
        };
        let o = sample_odometry(3);
        write(
            "cdr",
            &format!("imu-{tag}"),
            &cdr::encode_imu(&sample_imu(3), e),
        );
        write(
            "cdr",
            &format!("odometry-{tag}"),
            &cdr::encode_odometry(&o, e),
        );
        let p = PoseWithCovarianceStamped {
            header: o.header.clone(),
            pose: o.pose,
        };
        write(
            "cdr",
            &format!("pose-{tag}"),
            &cdr::encode_pose_with_covariance_stamped(&p, e),
        );
    }
    for (name, bytes) in ["zstd", "uncompressed", "lz4", "unchunked"]
        .iter()
        .zip(bags())
    {
        write("bag", &format!("{name}.mcap"), bytes);
        write("inspect", &format!("{name}.mcap"), bytes);
    }
    write("validation_csv", "validation.csv", VALIDATION.as_bytes());
}
