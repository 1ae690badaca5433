//! Bounded parsing of the MCAP records the reader takes from a file: every length field (string,
//! byte array, map, chunk size, record inside a chunk) is checked against the bytes that are
//! really there before anything is allocated for it, so a damaged file gives an error that
//! names the field instead of an allocation the size of a corrupt number.
//!
//! Top-level records are parsed here from their body (whose length the reader already checked
//! against the file). Chunks are decompressed and CRC-checked by `mcap`'s sans-io
//! [`LinearReader`], fed from memory with a record length limit of the chunk's own declared
//! size, which [`ChunkInfo::parse`] caps at [`MAX_CHUNK_UNCOMPRESSED`]: without that limit the
//! crate reserves whatever length a damaged chunk decompresses to (an abort, not an error).
//!
//! zstd chunks are decompressed by [`BoundedZstd`], whose window is capped at
//! [`zstd_window_log_max`]: the chunk's declared uncompressed size rounded up to a power of two,
//! at least [`ZSTD_WINDOW_LOG_FLOOR`] (8 MiB, what zstd levels up to 19 use when the input size
//! is not known), so a frame header cannot make the decoder allocate zstd's default limit of
//! 128 MiB for a small chunk; a frame asking for more is refused (the chunk is reported damaged).

use std::collections::BTreeMap;

use mcap::records::op;
use mcap::sans_io::decompressor::{DecompressResult, Decompressor};
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
use mcap::{McapError, McapResult};

/// A chunk that says it decompresses to more than this is damaged (the recorder's chunks are
/// about its `chunk_size` plus one message; a log file rotates long before this size).
pub const MAX_CHUNK_UNCOMPRESSED: u64 = 256 << 20;

/// Opcode, u64 length.
pub const RECORD_HEADER_LEN: u64 = 9;
/// Chunk header without its compression name: start and end times, uncompressed size and CRC,
/// the name's length, compressed size.
const CHUNK_FIXED_LEN: u64 = 8 + 8 + 8 + 4 + 4 + 8;
/// Compressions a chunk may name (MCAP spec: none, zstd, lz4).
const COMPRESSIONS: [&str; 3] = ["", "zstd", "lz4"];

/// Reads the fields of one record body, never past its end.
struct Fields<'a> {
    body: &'a [u8],
    pos: usize,
    record: &'static str,
}

impl<'a> Fields<'a> {
    fn new(record: &'static str, body: &'a [u8]) -> Self {
        Fields {
            body,
            pos: 0,
            record,
        }
    }

    fn take(&mut self, n: u64, field: &str) -> Result<&'a [u8], String> {
        let left = self.body.len() - self.pos;
        match usize::try_from(n) {
            Ok(n) if n <= left => {
                let s = &self.body[self.pos..self.pos + n];
                self.pos += n;
                Ok(s)
            }
            _ => Err(format!(
                "{} record: {field} needs {n} bytes at byte {} of the record, only {left} left",
                self.record, self.pos
            )),
        }
    }

    fn array<const N: usize>(&mut self, field: &str) -> Result<[u8; N], String> {
        let s = self.take(N as u64, field)?;
        let mut a = [0u8; N];
        a.copy_from_slice(s);
        Ok(a)
    }
    fn u16(&mut self, field: &str) -> Result<u16, String> {
        self.array(field).map(u16::from_le_bytes)
    }
    fn u32(&mut self, field: &str) -> Result<u32, String> {
        self.array(field).map(u32::from_le_bytes)
    }
    fn u64(&mut self, field: &str) -> Result<u64, String> {
        self.array(field).map(u64::from_le_bytes)
    }

    /// u32 length, then that many bytes.
    fn bytes(&mut self, field: &str) -> Result<&'a [u8], String> {
        let n = self.u32(field)?;
        self.take(u64::from(n), field)
    }

    fn string(&mut self, field: &str) -> Result<String, String> {
        let at = self.pos;
        let b = self.bytes(field)?;
        String::from_utf8(b.to_vec())
            .map_err(|_| format!("{} record: {field} at byte {at} is not UTF-8", self.record))
    }

    /// u32 byte length, then key/value strings filling exactly that many bytes.
    fn string_map(&mut self, field: &str) -> Result<BTreeMap<String, String>, String> {
        let mut inner = Fields::new(self.record, self.bytes(field)?);
        let mut map = BTreeMap::new();
        while inner.pos < inner.body.len() {
            let k = inner.string(field)?;
            let v = inner.string(field)?;
            if map.contains_key(&k) {
                return Err(format!(
                    "{} record: {field} has key {k:?} twice",
                    self.record
                ));
            }
            map.insert(k, v);
        }
        Ok(map)
    }

    fn rest(&mut self) -> &'a [u8] {
        let s = &self.body[self.pos..];
        self.pos = self.body.len();
        s
    }
}

/// The records the reader uses, borrowing their payloads from the body.
#[derive(Debug)]
pub enum Parsed<'a> {
    Header {
        profile: String,
        library: String,
    },
    Schema {
        id: u16,
        name: String,
        encoding: String,
        data: &'a [u8],
    },
    Channel {
        id: u16,
        schema_id: u16,
        topic: String,
        message_encoding: String,
        metadata: BTreeMap<String, String>,
    },
    Message {
        channel_id: u16,
        sequence: u32,
        log_time: u64,
        publish_time: u64,
        data: &'a [u8],
    },
    Metadata {
        name: String,
        entries: BTreeMap<String, String>,
    },
    /// Any other record (indexes, statistics, attachments, …): nothing for the reader.
    Other,
}

/// Parses the body of a header, schema, channel, message or metadata record; other opcodes give
/// [`Parsed::Other`].
pub fn parse(opcode: u8, body: &[u8]) -> Result<Parsed<'_>, String> {
    Ok(match opcode {
        op::HEADER => {
            let mut f = Fields::new("header", body);
            Parsed::Header {
                profile: f.string("profile")?,
                library: f.string("library")?,
            }
        }
        op::SCHEMA => {
            let mut f = Fields::new("schema", body);
            Parsed::Schema {
                id: f.u16("id")?,
                name: f.string("name")?,
                encoding: f.string("encoding")?,
                data: f.bytes("data")?,
            }
        }
        op::CHANNEL => {
            let mut f = Fields::new("channel", body);
            Parsed::Channel {
                id: f.u16("id")?,
                schema_id: f.u16("schema_id")?,
                topic: f.string("topic")?,
                message_encoding: f.string("message_encoding")?,
                metadata: f.string_map("metadata")?,
            }
        }
        op::MESSAGE => {
            let mut f = Fields::new("message", body);
            Parsed::Message {
                channel_id: f.u16("channel_id")?,
                sequence: f.u32("sequence")?,
                log_time: f.u64("log_time")?,
                publish_time: f.u64("publish_time")?,
                data: f.rest(),
            }
        }
        op::METADATA => {
            let mut f = Fields::new("metadata", body);
            Parsed::Metadata {
                name: f.string("name")?,
                entries: f.string_map("metadata")?,
            }
        }
        _ => Parsed::Other,
    })
}

/// The header of a chunk record, checked against the record's length.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ChunkInfo {
    pub start_time: u64,
    pub end_time: u64,
    pub uncompressed_size: u64,
    pub compression: String,
    pub compressed_size: u64,
    /// Bytes of the body before the compressed records.
    pub header_len: u64,
}

impl ChunkInfo {
    /// Parses and checks a chunk header: the compressed records fit in the body, the
    /// compression is one MCAP names, the uncompressed size is at most
    /// [`MAX_CHUNK_UNCOMPRESSED`] (and equals the compressed size without compression).
    pub fn parse(body: &[u8]) -> Result<ChunkInfo, String> {
        ChunkInfo::parse_prefix(body, body.len() as u64)
    }

    /// [`ChunkInfo::parse`] from the first bytes of a body of `body_len` bytes.
    fn parse_prefix(prefix: &[u8], body_len: u64) -> Result<ChunkInfo, String> {
        let mut f = Fields::new("chunk", prefix);
        let start_time = f.u64("message_start_time")?;
        let end_time = f.u64("message_end_time")?;
        let uncompressed_size = f.u64("uncompressed_size")?;
        let _crc = f.u32("uncompressed_crc")?;
        let name = f.bytes("compression")?;
        let compressed_size = f.u64("compressed_size")?;
        let header_len = f.pos as u64;
        let compression = match COMPRESSIONS.iter().find(|c| c.as_bytes() == name) {
            Some(c) => (*c).to_string(),
            None => {
                return Err(format!(
                    "chunk compression {:?} is none of \"\", \"zstd\", \"lz4\"",
                    String::from_utf8_lossy(&name[..name.len().min(32)])
                ));
            }
        };
        let data_len = body_len.saturating_sub(header_len);
        if compressed_size > data_len {
            return Err(format!(
                "chunk declares {compressed_size} compressed bytes, its record holds {data_len}"
            ));
        }
        if uncompressed_size > MAX_CHUNK_UNCOMPRESSED {
            return Err(format!(
                "chunk declares {uncompressed_size} uncompressed bytes, more than the \
                 {MAX_CHUNK_UNCOMPRESSED}-byte limit of a chunk"
            ));
        }
        if compression.is_empty() && uncompressed_size != compressed_size {
            return Err(format!(
                "uncompressed chunk declares {uncompressed_size} bytes but holds {compressed_size}"
            ));
        }
        Ok(ChunkInfo {
            start_time,
            end_time,
            uncompressed_size,
            compression,
            compressed_size,
            header_len,
        })
    }
}

/// Decompresses a chunk (its record body, header checked by [`ChunkInfo::parse`]), checks its
/// CRC and calls `each(opcode, body)` for every record in it, in order. Nothing in the chunk can
/// make this allocate more than the chunk's declared uncompressed size (at most
/// [`MAX_CHUNK_UNCOMPRESSED`]) plus its compressed size, and a zstd window of at most
/// [`zstd_window_log_max`].
pub fn chunk_records(
    body: &[u8],
    info: &ChunkInfo,
    mut each: impl FnMut(u8, &[u8]) -> Result<(), String>,
) -> Result<(), String> {
    let limit = info.uncompressed_size.max(body.len() as u64);
    let limit = usize::try_from(limit).map_err(|_| format!("chunk of {limit} bytes"))?;
    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_skip_start_magic(true)
            .with_skip_end_magic(true)
            .with_validate_chunk_crcs(true)
            .with_record_length_limit(limit),
    );
    if info.compression == "zstd" {
        let decoder = BoundedZstd::new(zstd_window_log_max(info.uncompressed_size))
            .map_err(|e| format!("chunk (\"zstd\"): {e}"))?;
        reader
            .add_decompressor(decoder)
            .map_err(|e| format!("chunk (\"zstd\"): {e}"))?;
    }
    // The chunk record as it is in the file: opcode, length, body.
    let mut head = [0u8; RECORD_HEADER_LEN as usize];
    head[0] = op::CHUNK;
    head[1..].copy_from_slice(&(body.len() as u64).to_le_bytes());
    let mut fed = 0usize;
    let total = head.len() + body.len();
    let compression = &info.compression;
    while let Some(event) = reader.next_event() {
        match event.map_err(|e| format!("chunk ({compression:?}): {e}"))? {
            LinearReadEvent::ReadRequest(need) => {
                let n = need.min(total - fed);
                let dst = reader.insert(n);
                let mut written = 0;
                while written < n {
                    let at = fed + written;
                    let src = if at < head.len() {
                        &head[at..]
                    } else {
                        &body[at - head.len()..]
                    };
                    let k = src.len().min(n - written);
                    dst[written..written + k].copy_from_slice(&src[..k]);
                    written += k;
                }
                reader.notify_read(n);
                fed += n;
            }
            LinearReadEvent::Record { data, opcode } => each(opcode, data)?,
        }
    }
    Ok(())
}

/// The smallest zstd window cap (log2 bytes): 8 MiB, the largest window zstd's levels up to 19
/// choose when the input size is not known (the recorder compresses chunks streaming).
pub const ZSTD_WINDOW_LOG_FLOOR: u32 = 23;
/// zstd's own default cap (log2 bytes, 128 MiB).
const ZSTD_WINDOW_LOG_DEFAULT_MAX: u32 = 27;

/// The window cap (log2 bytes) for a zstd chunk of `uncompressed_size` bytes: a window larger
/// than the whole output is never needed, so the size rounded up to a power of two, at least
/// [`ZSTD_WINDOW_LOG_FLOOR`], at most zstd's default 27.
pub fn zstd_window_log_max(uncompressed_size: u64) -> u32 {
    let needed = u64::BITS - uncompressed_size.saturating_sub(1).leading_zeros();
    needed.clamp(ZSTD_WINDOW_LOG_FLOOR, ZSTD_WINDOW_LOG_DEFAULT_MAX)
}

/// `mcap`'s streaming zstd chunk decoder with a window cap (`ZSTD_d_windowLogMax`).
pub struct BoundedZstd {
    stream: zstd::zstd_safe::DStream<'static>,
    need: usize,
}

fn zstd_error(code: usize) -> McapError {
    McapError::DecompressionError(zstd::zstd_safe::get_error_name(code).into())
}

impl BoundedZstd {
    pub fn new(window_log_max: u32) -> Result<BoundedZstd, McapError> {
        let mut stream = zstd::zstd_safe::DStream::create();
        stream.init().map_err(zstd_error)?;
        stream
            .set_parameter(zstd::zstd_safe::DParameter::WindowLogMax(window_log_max))
            .map_err(zstd_error)?;
        Ok(BoundedZstd { stream, need: 0 })
    }
}

impl Decompressor for BoundedZstd {
    fn next_read_size(&self) -> usize {
        self.need
    }

    fn decompress(&mut self, src: &[u8], dst: &mut [u8]) -> McapResult<DecompressResult> {
        let mut input = zstd::zstd_safe::InBuffer::around(src);
        let mut output = zstd::zstd_safe::OutBuffer::around(dst);
        self.need = self
            .stream
            .decompress_stream(&mut output, &mut input)
            .map_err(zstd_error)?;
        Ok(DecompressResult {
            consumed: input.pos,
            wrote: output.pos(),
        })
    }

    fn reset(&mut self) -> McapResult<()> {
        self.need = 0;
        // Session only: the window cap stays.
        self.stream
            .reset(zstd::zstd_safe::ResetDirective::SessionOnly)
            .map_err(zstd_error)?;
        Ok(())
    }

    fn name(&self) -> &'static str {
        "zstd"
    }
}

/// Whether `window` (the bytes at some file offset, `after` bytes to the end of the file from
/// there) starts a record the reader can resynchronize on after damaged framing: a chunk whose
/// header agrees with its length, a Data End record, or the footer right before the end magic.
pub fn plausible_record_start(window: &[u8], after: u64) -> bool {
    let Some((&opcode, rest)) = window.split_first() else {
        return false;
    };
    let Some(len) = rest.get(..8).and_then(|b| b.try_into().ok()) else {
        return false;
    };
    let len = u64::from_le_bytes(len);
    if len > after.saturating_sub(RECORD_HEADER_LEN) {
        return false;
    }
    match opcode {
        op::CHUNK => {
            let body = &rest[8..];
            if len < CHUNK_FIXED_LEN || body.len() < CHUNK_FIXED_LEN as usize {
                return false;
            }
            let name_len = u32::from_le_bytes([body[28], body[29], body[30], body[31]]) as usize;
            let header_len = CHUNK_FIXED_LEN as usize + name_len;
            if name_len > 4 || body.len() < header_len {
                return false;
            }
            // A consistent header whose compressed size says exactly how long the record is.
            ChunkInfo::parse_prefix(&body[..header_len], len).is_ok_and(|c| {
                c.header_len + c.compressed_size == len && c.start_time <= c.end_time
            })
        }
        op::DATA_END => len == 4,
        op::FOOTER => len == 20 && after == RECORD_HEADER_LEN + 20 + 8,
        _ => false,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zstd_window_cap() {
        assert_eq!(zstd_window_log_max(0), 23);
        assert_eq!(zstd_window_log_max(100_000), 23);
        assert_eq!(zstd_window_log_max(1 << 23), 23);
        assert_eq!(zstd_window_log_max((1 << 23) + 1), 24);
        assert_eq!(zstd_window_log_max(MAX_CHUNK_UNCOMPRESSED), 27);
    }

    fn string(s: &str) -> Vec<u8> {
        let mut v = (s.len() as u32).to_le_bytes().to_vec();
        v.extend_from_slice(s.as_bytes());
        v
    }

    #[test]
    fn lengths_past_the_body_are_errors_not_allocations() {
        let mut body = 7u16.to_le_bytes().to_vec();
        body.extend(string("gridsentry_msgs/msg/X"));
        body.extend(u32::MAX.to_le_bytes()); // encoding: 4 GiB declared
        let e = parse(op::SCHEMA, &body).unwrap_err();
        assert!(
            e.contains("schema record: encoding needs 4294967295 bytes"),
            "{e}"
        );

        let mut map = string("k");
        map.extend(string("v"));
        let mut body = string("m");
        body.extend((map.len() as u32 + 1).to_le_bytes());
        body.extend(&map);
        let e = parse(op::METADATA, &body).unwrap_err();
        assert!(e.contains("metadata needs"), "{e}");
        body.push(0);
        let e = parse(op::METADATA, &body).unwrap_err();
        assert!(e.contains("metadata needs"), "{e}");
        let mut ok = string("m");
        ok.extend((map.len() as u32).to_le_bytes());
        ok.extend(&map);
        match parse(op::METADATA, &ok).unwrap() {
            Parsed::Metadata { name, entries } => {
                assert_eq!(name, "m");
                assert_eq!(entries.get("k").map(String::as_str), Some("v"));
            }
            other => panic!("{other:?}"),
        }
    }

    fn chunk_body(uncompressed: u64, name: &str, compressed: u64, data: usize) -> Vec<u8> {
        let mut b = Vec::new();
        b.extend(1u64.to_le_bytes());
        b.extend(2u64.to_le_bytes());
        b.extend(uncompressed.to_le_bytes());
        b.extend(0u32.to_le_bytes());
        b.extend(string(name));
        b.extend(compressed.to_le_bytes());
        b.extend(std::iter::repeat_n(0u8, data));
        b
    }

    #[test]
    fn chunk_headers_are_checked() {
        assert!(ChunkInfo::parse(&chunk_body(100, "zstd", 10, 10)).is_ok());
        let e = ChunkInfo::parse(&chunk_body(0x40_3480_0000, "zstd", 10, 10)).unwrap_err();
        assert!(e.contains("uncompressed bytes, more than"), "{e}");
        let e = ChunkInfo::parse(&chunk_body(100, "zstd", 11, 10)).unwrap_err();
        assert!(
            e.contains("declares 11 compressed bytes, its record holds 10"),
            "{e}"
        );
        let e = ChunkInfo::parse(&chunk_body(100, "gzip", 10, 10)).unwrap_err();
        assert!(e.contains("\"gzip\""), "{e}");
        let e = ChunkInfo::parse(&chunk_body(100, "", 10, 10)).unwrap_err();
        assert!(e.contains("uncompressed chunk"), "{e}");
    }

    #[test]
    fn resync_candidates() {
        let body = chunk_body(100, "zstd", 10, 10);
        let mut rec = vec![op::CHUNK];
        rec.extend((body.len() as u64).to_le_bytes());
        rec.extend(&body);
        assert!(plausible_record_start(&rec, rec.len() as u64));
        assert!(!plausible_record_start(&rec, rec.len() as u64 - 1));
        rec[1] ^= 1;
        assert!(!plausible_record_start(&rec, 1 << 20));
        let mut de = vec![op::DATA_END];
        de.extend(4u64.to_le_bytes());
        assert!(plausible_record_start(&de, 13));
        let mut footer = vec![op::FOOTER];
        footer.extend(20u64.to_le_bytes());
        assert!(plausible_record_start(&footer, 37));
        assert!(!plausible_record_start(&footer, 38));
        assert!(!plausible_record_start(&[0u8; 64], 1 << 20));
    }
}
