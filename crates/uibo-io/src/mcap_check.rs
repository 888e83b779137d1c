//! MCAP records checked before the `mcap` crate parses them.
//!
//! `mcap` 0.26's record parser (binrw) reserves the length a string or byte field declares
//! before it checks that length against the record, so a garbled 4-byte length (a 3.8 GB topic
//! name in a 4 kB file) reserves gigabytes, and where the allocation fails (strict overcommit,
//! `ulimit -v`, a small robot computer) the process aborts. [`check_record`] walks every
//! length-prefixed field of each opcode of the MCAP specification and refuses a record in which
//! one does not fit; the readers here ([`CheckedRecords`] for a file in memory,
//! [`CheckedMessages`] for a stream) call it on every record, top-level and inside
//! (decompressed) chunks, before [`mcap::parse_record`].

use std::io::Read;
use std::sync::Arc;

/// Why a record could not be read.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RecordError {
    /// A length field does not fit its record ([`check_record`]'s message).
    #[error("{0}")]
    Field(String),
    /// The mcap library refused the record or the stream.
    #[error(transparent)]
    Mcap(#[from] mcap::McapError),
    /// The source could not be read.
    #[error(transparent)]
    Io(#[from] std::io::Error),
}

type Result<T, E = RecordError> = std::result::Result<T, E>;
use mcap::records::Record;
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};

/// Reads the fields of one record body in order, each checked against what is left.
struct Fields<'a> {
    body: &'a [u8],
    at: usize,
    opcode: u8,
}

impl<'a> Fields<'a> {
    fn fail(&self, field: &str, needed: u64) -> String {
        format!(
            "a record of opcode {:#04x} ({} bytes) declares a {field} of {needed} bytes at byte \
             {}, but only {} bytes are left in the record",
            self.opcode,
            self.body.len(),
            self.at,
            self.body.len() - self.at
        )
    }

    fn take(&mut self, field: &str, n: u64) -> Result<&'a [u8], String> {
        let left = (self.body.len() - self.at) as u64;
        if n > left {
            return Err(self.fail(field, n));
        }
        let n = n as usize;
        let out = &self.body[self.at..self.at + n];
        self.at += n;
        Ok(out)
    }

    fn fixed(&mut self, field: &str, n: u64) -> Result<(), String> {
        self.take(field, n).map(|_| ())
    }

    fn u32(&mut self, field: &str) -> Result<u64, String> {
        let b = self.take(field, 4)?;
        Ok(u64::from(u32::from_le_bytes([b[0], b[1], b[2], b[3]])))
    }

    fn u64(&mut self, field: &str) -> Result<u64, String> {
        let b = self.take(field, 8)?;
        let mut w = [0u8; 8];
        w.copy_from_slice(b);
        Ok(u64::from_le_bytes(w))
    }

    /// A string or byte array with a 4-byte length.
    fn string(&mut self, field: &str) -> Result<(), String> {
        let n = self.u32(field)?;
        self.fixed(field, n)
    }

    /// A byte array with an 8-byte length.
    fn bytes64(&mut self, field: &str) -> Result<(), String> {
        let n = self.u64(field)?;
        self.fixed(field, n)
    }

    /// A map with a 4-byte length in bytes; `entry` checks one entry inside it.
    fn map(
        &mut self,
        field: &str,
        entry: impl Fn(&mut Fields<'a>) -> Result<(), String>,
    ) -> Result<(), String> {
        let n = self.u32(field)?;
        let inner = self.take(field, n)?;
        let mut f = Fields {
            body: inner,
            at: 0,
            opcode: self.opcode,
        };
        while f.at < inner.len() {
            entry(&mut f)?;
        }
        Ok(())
    }
}

/// Checks that every field of the record body `body` of `opcode` fits in it (the MCAP
/// specification's layouts: strings and byte arrays with 4-byte lengths, chunk records and
/// attachment data with 8-byte lengths, maps with a 4-byte byte length). Unknown opcodes are
/// left alone (the format allows them; `mcap` skips them).
pub fn check_record(opcode: u8, body: &[u8]) -> Result<(), String> {
    let mut f = Fields {
        body,
        at: 0,
        opcode,
    };
    let strings = |f: &mut Fields<'_>| -> Result<(), String> {
        f.string("map key")?;
        f.string("map value")
    };
    match opcode {
        // Header: profile, library
        0x01 => {
            f.string("profile")?;
            f.string("library")?;
        }
        // Footer: summary start, summary offset start, summary CRC
        0x02 => f.fixed("footer", 20)?,
        // Schema: id, name, encoding, data
        0x03 => {
            f.fixed("schema id", 2)?;
            f.string("schema name")?;
            f.string("schema encoding")?;
            f.string("schema data")?;
        }
        // Channel: id, schema id, topic, message encoding, metadata
        0x04 => {
            f.fixed("channel ids", 4)?;
            f.string("topic")?;
            f.string("message encoding")?;
            f.map("channel metadata", strings)?;
        }
        // Message: channel id, sequence, log time, publish time, then the data
        0x05 => f.fixed("message header", 22)?,
        // Chunk: start and end time, uncompressed size and CRC, compression, records
        0x06 => {
            f.fixed("chunk header", 28)?;
            f.string("chunk compression")?;
            f.bytes64("chunk records")?;
        }
        // Message index: channel id, (log time, offset) pairs
        0x07 => {
            f.fixed("channel id", 2)?;
            f.map("message index entries", |f| {
                f.fixed("message index entry", 16)
            })?;
        }
        // Chunk index: times, chunk offset and length, message index offsets, message index
        // length, compression, compressed and uncompressed size
        0x08 => {
            f.fixed("chunk index header", 32)?;
            f.map("message index offsets", |f| {
                f.fixed("message index offset", 10)
            })?;
            f.fixed("message index length", 8)?;
            f.string("chunk index compression")?;
            f.fixed("chunk index sizes", 16)?;
        }
        // Attachment: log and create time, name, media type, data, CRC
        0x09 => {
            f.fixed("attachment times", 16)?;
            f.string("attachment name")?;
            f.string("attachment media type")?;
            f.bytes64("attachment data")?;
            f.fixed("attachment CRC", 4)?;
        }
        // Attachment index: offset, length, log and create time, data size, name, media type
        0x0A => {
            f.fixed("attachment index header", 40)?;
            f.string("attachment index name")?;
            f.string("attachment index media type")?;
        }
        // Statistics: counts and times, then per-channel message counts
        0x0B => {
            f.fixed("statistics counts", 42)?;
            f.map("channel message counts", |f| {
                f.fixed("channel message count", 10)
            })?;
        }
        // Metadata: name, metadata
        0x0C => {
            f.string("metadata name")?;
            f.map("metadata", strings)?;
        }
        // Metadata index: offset, length, name
        0x0D => {
            f.fixed("metadata index header", 16)?;
            f.string("metadata index name")?;
        }
        // Summary offset: group opcode, start, length
        0x0E => f.fixed("summary offset", 17)?,
        // Data end: data section CRC
        0x0F => f.fixed("data end", 4)?,
        _ => {}
    }
    Ok(())
}

/// Checks, then parses one record.
fn parse_checked(opcode: u8, data: &[u8]) -> Result<Record<'static>> {
    check_record(opcode, data).map_err(RecordError::Field)?;
    Ok(mcap::parse_record(opcode, data)?.into_owned())
}

/// The records of an MCAP file (or of a chunk's record area) in memory, each checked by
/// [`check_record`] before it is parsed; chunks are yielded whole (their inner records are read
/// with [`CheckedRecords::sans_magic`] on the decompressed area).
pub struct CheckedRecords<'a> {
    buf: &'a [u8],
    reader: LinearReader,
}

impl<'a> CheckedRecords<'a> {
    /// A whole file: the magic at both ends is checked; record lengths are bounded by the file.
    pub fn new(buf: &'a [u8]) -> Self {
        CheckedRecords {
            buf,
            reader: LinearReader::new_with_options(
                LinearReaderOptions::default()
                    .with_record_length_limit(buf.len())
                    .with_emit_chunks(true),
            ),
        }
    }

    /// Records without the magic around them (a chunk's record area).
    pub fn sans_magic(buf: &'a [u8]) -> Self {
        CheckedRecords {
            buf,
            reader: LinearReader::new_with_options(
                LinearReaderOptions::default()
                    .with_record_length_limit(buf.len())
                    .with_skip_end_magic(true)
                    .with_skip_start_magic(true),
            ),
        }
    }
}

impl Iterator for CheckedRecords<'_> {
    type Item = Result<Record<'static>>;

    fn next(&mut self) -> Option<Self::Item> {
        while let Some(event) = self.reader.next_event() {
            match event {
                Ok(LinearReadEvent::ReadRequest(need)) => {
                    let len = self.buf.len().min(need);
                    let (head, rest) = self.buf.split_at(len);
                    self.reader.insert(len).copy_from_slice(head);
                    self.reader.notify_read(len);
                    self.buf = rest;
                }
                Ok(LinearReadEvent::Record { opcode, data }) => {
                    return Some(parse_checked(opcode, data));
                }
                Err(e) => return Some(Err(e.into())),
            }
        }
        None
    }
}

/// A message of a [`CheckedMessages`] stream: its channel and its bytes.
#[derive(Debug, Clone)]
pub struct CheckedMessage {
    /// The channel it was published on.
    pub channel: Arc<mcap::Channel<'static>>,
    /// Its sequence number.
    pub sequence: u32,
    /// Its log time (ns).
    pub log_time: u64,
    /// Its serialised data.
    pub data: Vec<u8>,
}

/// The messages of an MCAP stream in file order, like `mcap::io::MessageReader` (chunks
/// decompressed, schemas and channels accumulated, read to the end magic), with every record
/// checked by [`check_record`] before it is parsed. The summary's schemas and channels must
/// repeat those of the data section (a differing one is an error, which `mcap`'s reader would
/// not check).
pub struct CheckedMessages<R> {
    source: R,
    reader: LinearReader,
    channels: mcap::read::ChannelAccumulator<'static>,
    done: bool,
}

impl<R: Read> CheckedMessages<R> {
    /// Reads `source` with `options` (`emit_chunks` is always off: the records inside chunks
    /// are what is read).
    pub fn new(source: R, options: LinearReaderOptions) -> Self {
        CheckedMessages {
            source,
            reader: LinearReader::new_with_options(options.with_emit_chunks(false)),
            channels: mcap::read::ChannelAccumulator::default(),
            done: false,
        }
    }

    fn step(&mut self) -> Option<Result<CheckedMessage>> {
        loop {
            let event = match self.reader.next_event()? {
                Ok(event) => event,
                Err(e) => return Some(Err(e.into())),
            };
            match event {
                LinearReadEvent::ReadRequest(need) => {
                    let read = loop {
                        match self.source.read(self.reader.insert(need)) {
                            Ok(n) => break n,
                            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                            Err(e) => return Some(Err(e.into())),
                        }
                    };
                    self.reader.notify_read(read);
                }
                LinearReadEvent::Record { opcode, data } => {
                    let record = match parse_checked(opcode, data) {
                        Ok(r) => r,
                        Err(e) => return Some(Err(e)),
                    };
                    match record {
                        Record::Schema { header, data } => {
                            let data = std::borrow::Cow::Owned(data.into_owned());
                            if let Err(e) = self.channels.add_schema(header, data) {
                                return Some(Err(e.into()));
                            }
                        }
                        Record::Channel(channel) => {
                            if let Err(e) = self.channels.add_channel(channel) {
                                return Some(Err(e.into()));
                            }
                        }
                        Record::Message { header, data } => {
                            let Some(channel) = self.channels.get(header.channel_id) else {
                                return Some(Err(mcap::McapError::UnknownChannel(
                                    header.sequence,
                                    header.channel_id,
                                )
                                .into()));
                            };
                            return Some(Ok(CheckedMessage {
                                channel,
                                sequence: header.sequence,
                                log_time: header.log_time,
                                data: data.into_owned(),
                            }));
                        }
                        _ => {}
                    }
                }
            }
        }
    }
}

impl<R: Read> Iterator for CheckedMessages<R> {
    type Item = Result<CheckedMessage>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.done {
            return None;
        }
        let item = self.step();
        if !matches!(item, Some(Ok(_))) {
            self.done = true;
        }
        item
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn string(s: &[u8]) -> Vec<u8> {
        let mut v = (s.len() as u32).to_le_bytes().to_vec();
        v.extend_from_slice(s);
        v
    }

    #[test]
    fn a_field_longer_than_its_record_is_refused_by_name_and_a_good_record_passes() {
        let mut header = string(b"ros2");
        header.extend(string(b"uibo"));
        assert_eq!(check_record(0x01, &header), Ok(()));
        // a library string claiming 3.8 GB in a 17-byte record
        let mut bad = string(b"ros2");
        bad.extend(3_800_000_000u32.to_le_bytes());
        bad.extend_from_slice(b"uibo");
        let err = check_record(0x01, &bad).unwrap_err();
        assert!(
            err.contains("library") && err.contains("3800000000"),
            "{err}"
        );
        // a metadata map whose value overruns the map
        let mut meta = string(b"uibo.run");
        let mut entries = string(b"k");
        entries.extend(99u32.to_le_bytes());
        meta.extend((entries.len() as u32).to_le_bytes());
        meta.extend(entries);
        let err = check_record(0x0C, &meta).unwrap_err();
        assert!(err.contains("map value"), "{err}");
        // a message shorter than its fixed header
        assert!(check_record(0x05, &[0; 21]).is_err());
        assert_eq!(check_record(0x05, &[0; 22]), Ok(()));
        // unknown opcodes pass
        assert_eq!(check_record(0x80, &[1, 2, 3]), Ok(()));
    }
}
