//! `uibo inspect FILE.mcap`: what an MCAP file holds — channels (topic, schema, encoding,
//! message count), the time range, metadata records and attachments.
//!
//! The whole file is read record by record, chunks decompressed and their CRCs checked, so a
//! truncated or damaged file is an error naming the file rather than a partial report.

use std::collections::BTreeMap;
use std::io::{Read, Write};
use std::path::Path;

use crate::error::{Context as _, Error};
use crate::mcap_check::{CheckedRecords, RecordError};
use mcap::records::{ChunkHeader, Record};

/// One channel as the file declares it, with what was counted.
#[derive(Debug, Clone)]
struct ChannelInfo {
    topic: String,
    schema_id: u16,
    encoding: String,
    messages: u64,
}

/// Everything the report prints.
#[derive(Debug, Default)]
struct Report {
    profile: String,
    library: String,
    schemas: BTreeMap<u16, (String, String)>,
    channels: BTreeMap<u16, ChannelInfo>,
    time_range: Option<(u64, u64)>,
    metadata: Vec<(String, BTreeMap<String, String>)>,
    attachments: Vec<(String, String, usize)>,
}

/// Prints what the MCAP file at `path` holds to `out`: its channels (topic, schema name,
/// message encoding, message count), the time range of its messages, its metadata records and
/// its attachments.
///
/// Errors, naming the file, if it cannot be read or is not a complete, valid MCAP file
/// (truncated, bad magic, chunk CRC mismatch, a message on an undeclared channel).
pub fn inspect(path: &Path, out: &mut dyn Write) -> crate::Result<()> {
    if path.is_dir() {
        return Err(Error::IsADirectory {
            path: path.to_path_buf(),
            expected: "an MCAP file",
        });
    }
    let bytes = std::fs::read(path).io_context("cannot read", path)?;
    inspect_bytes(&bytes, path, out)
}

/// [`inspect`] on the bytes of an MCAP file already in memory; `path` only names it in the
/// report and in errors.
pub fn inspect_bytes(bytes: &[u8], path: &Path, out: &mut dyn Write) -> crate::Result<()> {
    let report = scan(bytes).map_err(|e| Error::InvalidMcap {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    print(&report, path, out).io_context("cannot print the report on", path)
}

type Result<T, E = RecordError> = std::result::Result<T, E>;

fn scan(bytes: &[u8]) -> Result<Report> {
    let mut report = Report::default();
    let mut footer = false;
    // Top-level records, chunks whole; every record length is checked against the file size.
    for record in CheckedRecords::new(bytes) {
        match record? {
            Record::Chunk { header, data } => {
                let records = decompress_chunk(&header, &data)?;
                for inner in CheckedRecords::sans_magic(&records) {
                    match inner? {
                        r @ (Record::Schema { .. }
                        | Record::Channel(_)
                        | Record::Message { .. }) => report.add(r)?,
                        other => {
                            return Err(RecordError::Field(format!(
                                "a chunk holds a record of opcode {:#04x}",
                                other.opcode()
                            )));
                        }
                    }
                }
            }
            Record::Footer(_) => footer = true,
            other => report.add(other)?,
        }
    }
    if !footer {
        return Err(RecordError::Field(
            "the file ends without a footer (was it finished?)".to_string(),
        ));
    }
    Ok(report)
}

/// The records of a chunk, decompressed and checked against its declared size and CRC.
///
/// The mcap crate's chunk reader sizes its buffer from the chunk header, so a damaged header can
/// make it allocate (and abort on) an absurd size; here memory grows only with the data that
/// really decompresses, up to the declared size.
fn decompress_chunk(header: &ChunkHeader, data: &[u8]) -> Result<Vec<u8>> {
    let declared = header.uncompressed_size;
    let limit = declared.saturating_add(1);
    let mut out = Vec::new();
    match header.compression.as_str() {
        "" => out.extend_from_slice(data),
        "zstd" => {
            zstd::stream::read::Decoder::new(data)
                .and_then(|d| d.take(limit).read_to_end(&mut out))
                .map_err(|e| {
                    RecordError::Field(format!("a zstd chunk does not decompress: {e}"))
                })?;
        }
        "lz4" => {
            lz4::Decoder::new(data)
                .and_then(|d| d.take(limit).read_to_end(&mut out))
                .map_err(|e| {
                    RecordError::Field(format!("an lz4 chunk does not decompress: {e}"))
                })?;
        }
        other => {
            return Err(RecordError::Field(format!(
                "a chunk uses unsupported compression {other:?}"
            )));
        }
    }
    if out.len() as u64 != declared {
        return Err(RecordError::Field(format!(
            "a chunk declares {declared} bytes uncompressed but holds {}",
            out.len()
        )));
    }
    if header.uncompressed_crc != 0 {
        let calculated = crc32fast::hash(&out);
        if calculated != header.uncompressed_crc {
            return Err(RecordError::Field(format!(
                "chunk CRC mismatch: saved {:#010x}, calculated {calculated:#010x}",
                header.uncompressed_crc
            )));
        }
    }
    Ok(out)
}

impl Report {
    /// Takes in one record of the data section (summary records only repeat what is there).
    fn add(&mut self, record: Record<'_>) -> Result<()> {
        match record {
            Record::Header(h) => {
                self.profile = h.profile;
                self.library = h.library;
            }
            Record::Schema { header, .. } => {
                self.schemas
                    .insert(header.id, (header.name, header.encoding));
            }
            Record::Channel(c) => {
                if c.schema_id != 0 && !self.schemas.contains_key(&c.schema_id) {
                    return Err(RecordError::Field(format!(
                        "channel {} ({}) refers to schema {} before it is defined",
                        c.id, c.topic, c.schema_id
                    )));
                }
                self.channels.entry(c.id).or_insert(ChannelInfo {
                    topic: c.topic,
                    schema_id: c.schema_id,
                    encoding: c.message_encoding,
                    messages: 0,
                });
            }
            Record::Message { header, .. } => {
                let Some(channel) = self.channels.get_mut(&header.channel_id) else {
                    return Err(RecordError::Field(format!(
                        "message {} is on channel {}, which is not declared",
                        header.sequence, header.channel_id
                    )));
                };
                channel.messages += 1;
                let t = header.log_time;
                self.time_range = Some(match self.time_range {
                    None => (t, t),
                    Some((start, end)) => (start.min(t), end.max(t)),
                });
            }
            Record::Metadata(m) => self.metadata.push((m.name, m.metadata)),
            Record::Attachment { header, data, .. } => {
                self.attachments
                    .push((header.name, header.media_type, data.len()));
            }
            _ => {}
        }
        Ok(())
    }
}

fn seconds(ns: u64) -> String {
    format!("{}.{:09}", ns / 1_000_000_000, ns % 1_000_000_000)
}

fn print(report: &Report, path: &Path, out: &mut dyn Write) -> std::io::Result<()> {
    let total: u64 = report.channels.values().map(|c| c.messages).sum();
    writeln!(out, "file:        {}", path.display())?;
    writeln!(out, "library:     {}", report.library)?;
    if !report.profile.is_empty() {
        writeln!(out, "profile:     {}", report.profile)?;
    }
    writeln!(out, "messages:    {total}")?;
    match report.time_range {
        Some((start, end)) => writeln!(
            out,
            "time range:  {} s .. {} s (duration {} s)",
            seconds(start),
            seconds(end),
            seconds(end - start)
        )?,
        None => writeln!(out, "time range:  none (no messages)")?,
    }
    writeln!(out, "channels:    {}", report.channels.len())?;
    let rows: Vec<[String; 4]> = report
        .channels
        .values()
        .map(|c| {
            let schema = match report.schemas.get(&c.schema_id) {
                Some((name, encoding)) => format!("{name} ({encoding})"),
                None => "(none)".to_string(),
            };
            [
                c.topic.clone(),
                schema,
                c.encoding.clone(),
                c.messages.to_string(),
            ]
        })
        .collect();
    let header = [
        "topic".to_string(),
        "schema".to_string(),
        "encoding".to_string(),
        "messages".to_string(),
    ];
    let mut widths = [0usize; 4];
    for row in std::iter::once(&header).chain(&rows) {
        for (w, cell) in widths.iter_mut().zip(row) {
            *w = (*w).max(cell.chars().count());
        }
    }
    for row in std::iter::once(&header).chain(&rows) {
        writeln!(
            out,
            "  {:<w0$}  {:<w1$}  {:<w2$}  {:>w3$}",
            row[0],
            row[1],
            row[2],
            row[3],
            w0 = widths[0],
            w1 = widths[1],
            w2 = widths[2],
            w3 = widths[3]
        )?;
    }
    writeln!(out, "metadata:    {}", report.metadata.len())?;
    for (name, entries) in &report.metadata {
        let pairs: Vec<String> = entries.iter().map(|(k, v)| format!("{k}={v}")).collect();
        writeln!(out, "  {name}: {}", pairs.join(", "))?;
    }
    writeln!(out, "attachments: {}", report.attachments.len())?;
    for (name, media_type, size) in &report.attachments {
        writeln!(out, "  {name} ({media_type}, {size} bytes)")?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
    use super::*;
    use crate::mcap_out::{RunMeta, TrialMcap};
    use uibo_sim::{ExperimentConfig, MethodSpec, run_trial_observed, trial};

    fn sample(dir: &Path) -> std::path::PathBuf {
        let config = ExperimentConfig {
            trials: 1,
            iterations: 2,
            ..Default::default()
        }
        .check()
        .unwrap();
        let domain = config.domain().clone();
        let terrain = trial::terrain(&config, 0).unwrap();
        let start = trial::start(&config, 0).unwrap();
        let path = dir.join("sample.mcap");
        let meta = RunMeta {
            version: "9.9.9",
            method: "bo-ducb",
            trial: 0,
            seed: 42,
            config_toml: "seed = 42\n",
        };
        let mcap = uibo_sim::config::McapConfig {
            grid: 4,
            ..Default::default()
        };
        let mut out =
            TrialMcap::create(&path, &meta, &terrain, &domain, &mcap, usize::MAX).unwrap();
        run_trial_observed(
            &config,
            MethodSpec::parse("bo-ducb").unwrap(),
            0,
            &terrain,
            &start,
            &mut |view| out.iteration(view).map_err(|e| e.chain().into()),
        )
        .unwrap();
        out.finish().unwrap();
        path
    }

    #[test]
    fn inspect_lists_channels_counts_time_range_metadata_and_attachments() {
        let dir = tempfile::tempdir().unwrap();
        let path = sample(dir.path());
        let mut text = Vec::new();
        inspect(&path, &mut text).unwrap();
        let text = String::from_utf8(text).unwrap();
        // 1 terrain grid + 10 channels × 3 iterations (the start and 2 planner iterations).
        assert!(text.contains("messages:    31"), "{text}");
        assert!(text.contains("channels:    11"), "{text}");
        assert!(text.contains("library:     foxglove-sdk-rust/"), "{text}");
        let terrain_row = text
            .lines()
            .find(|l| l.trim_start().starts_with("/terrain/true"))
            .unwrap();
        assert!(
            terrain_row.contains("foxglove.Grid (protobuf)"),
            "{terrain_row}"
        );
        assert!(terrain_row.trim_end().ends_with(" 1"), "{terrain_row}");
        let posterior_row = text
            .lines()
            .find(|l| l.trim_start().starts_with("/gp/posterior"))
            .unwrap();
        assert!(posterior_row.trim_end().ends_with(" 3"), "{posterior_row}");
        assert!(text.contains("time range:  0.000000000 s .. "), "{text}");
        assert!(
            text.contains("uibo.run: method=bo-ducb, seed=42, trial=0, version=9.9.9"),
            "{text}"
        );
        assert!(
            text.contains("config.toml (application/toml, 10 bytes)"),
            "{text}"
        );
    }

    #[test]
    fn truncated_damaged_and_garbage_files_are_errors_naming_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = sample(dir.path());
        let bytes = std::fs::read(&path).unwrap();
        let broken = dir.path().join("broken.mcap");
        let check = |case: &[u8], must_fail: bool| {
            std::fs::write(&broken, case).unwrap();
            let outcome = std::panic::catch_unwind(|| inspect(&broken, &mut Vec::new()));
            match outcome {
                Err(_) => panic!("inspect panicked on {} bytes", case.len()),
                Ok(Ok(())) => assert!(!must_fail, "{} bytes read as a valid file", case.len()),
                Ok(Err(e)) => {
                    let message = e.chain();
                    assert!(message.contains("broken.mcap"), "{message}");
                }
            }
        };
        for garbage in [&b""[..], b"not an mcap file at all", &[0xff; 4096]] {
            check(garbage, true);
        }
        // Every truncation point in the first and last kilobyte, and a spread in between: a file
        // cut anywhere is incomplete.
        let n = bytes.len();
        let cuts = (0..n.min(1024))
            .chain(n.saturating_sub(1024)..n)
            .chain((0..n).step_by(97));
        for k in cuts {
            check(&bytes[..k], true);
        }
        // Flipped bytes anywhere (a chunk CRC, a record length, an index): never a panic.
        for k in (0..n).step_by(7) {
            let mut b = bytes.clone();
            b[k] ^= 0x5a;
            check(&b, false);
        }
        let missing = inspect(&dir.path().join("missing.mcap"), &mut Vec::new()).unwrap_err();
        assert!(missing.chain().contains("missing.mcap"));
    }
}
