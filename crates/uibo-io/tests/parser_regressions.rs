//! Regression tests for the crashes the fuzzers found (`tests/fuzz_parsers.rs` and the
//! cargo-fuzz targets in `fuzz/`; see `docs/fuzzing.md`). Each input used to panic or abort
//! the process; each must now be an error naming the file.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::collections::BTreeMap;
use std::io::{Cursor, Write};
use std::path::Path;

use uibo_io::ros2::bag::{MessageKind, OnBadMessage, read_bag, read_bag_from};

const MAGIC: &[u8] = b"\x89MCAP0\r\n";

fn topics() -> BTreeMap<String, MessageKind> {
    [("/imu".to_string(), MessageKind::Imu)]
        .into_iter()
        .collect()
}

fn record(opcode: u8, body: &[u8]) -> Vec<u8> {
    let mut r = vec![opcode];
    r.extend_from_slice(&(body.len() as u64).to_le_bytes());
    r.extend_from_slice(body);
    r
}

fn string(s: &str) -> Vec<u8> {
    let mut b = (s.len() as u32).to_le_bytes().to_vec();
    b.extend_from_slice(s.as_bytes());
    b
}

/// The header record (profile "ros2", library "fuzz").
fn header() -> Vec<u8> {
    let mut body = string("ros2");
    body.extend(string("fuzz"));
    record(0x01, &body)
}

/// A chunk record holding `records` compressed with `compression` ("" or "zstd").
fn chunk(records: &[u8], compression: &str) -> Vec<u8> {
    let data = match compression {
        "" => records.to_vec(),
        "zstd" => zstd::encode_all(records, 0).unwrap(),
        other => panic!("{other}"),
    };
    let mut body = Vec::new();
    body.extend_from_slice(&0u64.to_le_bytes()); // message start time
    body.extend_from_slice(&0u64.to_le_bytes()); // message end time
    body.extend_from_slice(&(records.len() as u64).to_le_bytes()); // uncompressed size
    body.extend_from_slice(&0u32.to_le_bytes()); // uncompressed CRC (0: not checked)
    body.extend(string(compression));
    body.extend_from_slice(&(data.len() as u64).to_le_bytes());
    body.extend_from_slice(&data);
    record(0x06, &body)
}

/// Reads `bytes` as a bag through the streaming reader, in memory and from a file.
fn read_both(bytes: &[u8]) -> (String, String) {
    let in_memory = read_bag_from(
        Cursor::new(bytes),
        bytes.len() as u64,
        Path::new("crash.mcap"),
        &topics(),
        OnBadMessage::Skip,
        |_| Ok(()),
    )
    .unwrap_err();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("crash.mcap");
    std::fs::File::create(&path)
        .unwrap()
        .write_all(bytes)
        .unwrap();
    let from_file = read_bag(&path, &topics(), OnBadMessage::Skip, |_| Ok(())).unwrap_err();
    (in_memory.chain(), from_file.chain())
}

/// Found by `fuzz_parsers::bag_arbitrary_bytes_between_the_magics` (SIGABRT): a top-level
/// record whose 8-byte length says 1 TiB made the streaming reader size its buffer to the
/// length before reading ("memory allocation of 1099511627776 bytes failed").
#[test]
fn a_top_level_record_length_beyond_the_file_is_an_error_not_an_abort() {
    for len in [1u64 << 40, u64::MAX / 2, (1 << 32) + 7] {
        let mut bytes = MAGIC.to_vec();
        bytes.push(0x01);
        bytes.extend_from_slice(&len.to_le_bytes());
        bytes.extend_from_slice(&[0; 16]);
        bytes.extend_from_slice(MAGIC);
        let (in_memory, from_file) = read_both(&bytes);
        assert!(in_memory.contains("crash.mcap"), "{in_memory}");
        assert!(from_file.contains("crash.mcap"), "{from_file}");
    }
}

/// The same inside a chunk, uncompressed and zstd-compressed: the record length is read from
/// the decompressed bytes, so the chunk's own sizes are right and only the inner length lies.
#[test]
fn a_record_length_inside_a_chunk_beyond_any_bound_is_an_error_not_an_abort() {
    for compression in ["", "zstd"] {
        let mut inner = vec![0x03]; // a schema record...
        inner.extend_from_slice(&(1u64 << 40).to_le_bytes()); // ...of 1 TiB
        inner.extend_from_slice(&[0; 32]);
        let mut bytes = MAGIC.to_vec();
        bytes.extend(header());
        bytes.extend(chunk(&inner, compression));
        bytes.extend(record(0x0f, &[0; 4])); // data end
        bytes.extend(record(0x02, &[0; 20])); // footer
        bytes.extend_from_slice(MAGIC);
        let (in_memory, from_file) = read_both(&bytes);
        assert!(
            in_memory.contains("crash.mcap"),
            "{compression:?}: {in_memory}"
        );
        assert!(
            from_file.contains("crash.mcap"),
            "{compression:?}: {from_file}"
        );
    }
}

/// A schema record (opcode 0x03) claiming `len` bytes followed by `body`.
fn raw_record(opcode: u8, len: u64, body: &[u8]) -> Vec<u8> {
    let mut r = vec![opcode];
    r.extend_from_slice(&len.to_le_bytes());
    r.extend_from_slice(body);
    r
}

fn bag_with_chunk(inner: &[u8]) -> Vec<u8> {
    let mut bytes = MAGIC.to_vec();
    bytes.extend(header());
    bytes.extend(chunk(inner, ""));
    bytes.extend(record(0x0f, &[0; 4]));
    bytes.extend(record(0x02, &[0; 20]));
    bytes.extend_from_slice(MAGIC);
    bytes
}

/// Found by `fuzz_parsers::bag_mutated_samples` (shrunk to 18 zero bytes inserted into the
/// record area of an uncompressed chunk): a record inside an uncompressed chunk that is longer
/// than what is left of the chunk made `mcap`'s reader panic with "attempt to subtract with
/// overflow" (linear_reader.rs:745) in debug builds, and run past the chunk in release builds.
#[test]
fn a_record_overrunning_its_uncompressed_chunk_is_an_error_not_a_panic() {
    // 9 + 4 bytes of records in the chunk, the second record claims 100 bytes
    let mut inner = raw_record(0x0f, 4, &[0; 4]);
    inner.extend(raw_record(0x03, 100, &[0; 4]));
    let (in_memory, from_file) = read_both(&bag_with_chunk(&inner));
    for message in [in_memory, from_file] {
        assert!(message.contains("crash.mcap"), "{message}");
        assert!(
            message.contains("of 100 bytes, but only 4 bytes of the chunk are left"),
            "{message}"
        );
    }
}

/// The same with the chunk's record area ending inside a record header (5 of its 9 bytes).
#[test]
fn a_chunk_ending_inside_a_record_header_is_an_error_not_a_panic() {
    let mut inner = raw_record(0x0f, 4, &[0; 4]);
    inner.extend_from_slice(&[0x03, 0, 0, 0, 0]);
    let (in_memory, from_file) = read_both(&bag_with_chunk(&inner));
    for message in [in_memory, from_file] {
        assert!(message.contains("crash.mcap"), "{message}");
        assert!(
            message.contains("ends 5 bytes into a record header"),
            "{message}"
        );
    }
}

/// A well-framed uncompressed chunk still reads (the guard does not reject valid framing):
/// the reader gets to the end and reports the missing topic.
#[test]
fn a_well_framed_uncompressed_chunk_passes_the_framing_check() {
    let inner = raw_record(0x0f, 4, &[0; 4]);
    let (in_memory, _) = read_both(&bag_with_chunk(&inner));
    assert!(
        in_memory.contains("topic /imu has no messages in bag crash.mcap"),
        "{in_memory}"
    );
}
