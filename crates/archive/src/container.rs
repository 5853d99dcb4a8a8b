//! The archive container of `formats/archive.md`: the 64-byte prelude, the stream table,
//! and the streams (the capture's frame — its prelude, header and section table, kept
//! verbatim — then one per section, transformed by a [`Codec`] and compressed by zstd).
//!
//! Decoding trusts nothing: every size is checked against the limits, against the
//! capture's own header and table, and against what zstd can produce from the bytes
//! present, before anything is allocated; zstd decompresses into a buffer of exactly the
//! declared size and no more; every stream's compressed and decoded bytes are checked
//! against their CRC-32, the whole capture against its own.

use std::path::Path;

use piaf_format::{Capture, SectionKind};

use crate::codec::{self, Codec, Geometry};
use crate::error::{ArchiveError, ArchiveProblem};
use crate::lossy::{Loss, Precision};

/// First eight bytes of every archive.
pub const MAGIC: [u8; 8] = *b"PIAFARC\0";
/// Readers refuse another major version.
pub const VERSION_MAJOR: u16 = 1;
/// Readers accept any minor version of their major.
pub const VERSION_MINOR: u16 = 0;
const PRELUDE_LEN: usize = 64;
const ENTRY_LEN: usize = 48;
/// The frame and at most 256 sections (the capture's limit).
const MAX_STREAMS: u32 = 257;
const FRAME_TAG: [u8; 8] = *b"FRAME\0\0\0";
/// The capture's prelude, a header of at most 1 MiB padded to 64, 256 table entries.
const MAX_FRAME_BYTES: u64 = 64 + (1 << 20) + 64 + 256 * 48;
/// Bit 0 of the prelude's flags: sections of the original capture (`SUMS`) were left out.
pub const FLAG_SECTIONS_LEFT_OUT: u32 = 1;
/// A zstd block decodes to at most 128 KiB and takes at least 4 bytes (a run-length
/// block), so no zstd data decodes to more than 32 768 times its size (plus one block).
const ZSTD_MAX_RATIO: u64 = 32_768;

/// Bounds on what a decoder allocates.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Limits {
    /// Largest decoded capture accepted, in bytes.
    pub max_capture_bytes: u64,
}

impl Default for Limits {
    /// 64 GiB, a 16k² render at 256 spp; callers that know the memory free lower it.
    fn default() -> Self {
        Self {
            max_capture_bytes: 64 << 30,
        }
    }
}

/// One stream of an archive, as its table describes it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StreamSummary {
    /// The capture section's tag (`FRAME` for the capture's prelude, header and table).
    pub tag: String,
    pub codec: &'static str,
    /// Bytes of the section.
    pub decoded_len: u64,
    /// Bytes the stream takes in the archive.
    pub encoded_len: u64,
}

/// What an archive's prelude and table say, without decoding it.
#[derive(Debug, Clone, PartialEq)]
pub struct ArchiveSummary {
    pub major: u16,
    pub minor: u16,
    pub archive_len: u64,
    pub capture_len: u64,
    pub capture_crc32: u32,
    pub precision: Precision,
    /// What [`Precision::F16`] lost (zero when exact).
    pub loss: Loss,
    /// Whether sections of the original capture (`SUMS`) were left out.
    pub sections_left_out: bool,
    pub streams: Vec<StreamSummary>,
}

/// Whether `prefix` (a file's first bytes) starts like an archive.
pub fn is_archive(prefix: &[u8]) -> bool {
    prefix.starts_with(&MAGIC)
}

fn le_u16(b: &[u8], at: usize) -> u16 {
    u16::from_le_bytes(b[at..at + 2].try_into().expect("2 bytes"))
}
fn le_u32(b: &[u8], at: usize) -> u32 {
    u32::from_le_bytes(b[at..at + 4].try_into().expect("4 bytes"))
}
fn le_u64(b: &[u8], at: usize) -> u64 {
    u64::from_le_bytes(b[at..at + 8].try_into().expect("8 bytes"))
}

fn tag_name(tag: &[u8]) -> String {
    let end = tag.iter().position(|&c| c == 0).unwrap_or(tag.len());
    tag[..end]
        .iter()
        .map(|&c| if c.is_ascii_graphic() { c as char } else { '?' })
        .collect()
}

/// One row of the stream table.
#[derive(Debug, Clone, Copy)]
struct Entry {
    tag: [u8; 8],
    codec: u32,
    param: u32,
    decoded_len: u64,
    encoded_len: u64,
    encoded_crc32: u32,
    decoded_crc32: u32,
}

impl Entry {
    fn encode(&self) -> [u8; ENTRY_LEN] {
        let mut b = [0u8; ENTRY_LEN];
        b[0..8].copy_from_slice(&self.tag);
        b[8..12].copy_from_slice(&self.codec.to_le_bytes());
        b[12..16].copy_from_slice(&self.param.to_le_bytes());
        b[16..24].copy_from_slice(&self.decoded_len.to_le_bytes());
        b[24..32].copy_from_slice(&self.encoded_len.to_le_bytes());
        b[32..36].copy_from_slice(&self.encoded_crc32.to_le_bytes());
        b[36..40].copy_from_slice(&self.decoded_crc32.to_le_bytes());
        b
    }

    fn decode(b: &[u8]) -> Self {
        Self {
            tag: b[0..8].try_into().expect("8 bytes"),
            codec: le_u32(b, 8),
            param: le_u32(b, 12),
            decoded_len: le_u64(b, 16),
            encoded_len: le_u64(b, 24),
            encoded_crc32: le_u32(b, 32),
            decoded_crc32: le_u32(b, 36),
        }
    }
}

/// The prelude's fields after the magic.
#[derive(Debug, Clone, Copy)]
struct Prelude {
    major: u16,
    minor: u16,
    flags: u32,
    capture_len: u64,
    archive_len: u64,
    stream_count: u32,
    precision: u32,
    max_relative_error: f32,
    capture_crc32: u32,
    values_rounded: u64,
    table_crc32: u32,
}

impl Prelude {
    fn encode(&self) -> [u8; PRELUDE_LEN] {
        let mut b = [0u8; PRELUDE_LEN];
        b[0..8].copy_from_slice(&MAGIC);
        b[8..10].copy_from_slice(&self.major.to_le_bytes());
        b[10..12].copy_from_slice(&self.minor.to_le_bytes());
        b[12..16].copy_from_slice(&self.flags.to_le_bytes());
        b[16..24].copy_from_slice(&self.capture_len.to_le_bytes());
        b[24..32].copy_from_slice(&self.archive_len.to_le_bytes());
        b[32..36].copy_from_slice(&self.stream_count.to_le_bytes());
        b[36..40].copy_from_slice(&self.precision.to_le_bytes());
        b[40..44].copy_from_slice(&self.max_relative_error.to_le_bytes());
        b[44..48].copy_from_slice(&self.capture_crc32.to_le_bytes());
        b[48..56].copy_from_slice(&self.values_rounded.to_le_bytes());
        b[56..60].copy_from_slice(&self.table_crc32.to_le_bytes());
        let crc = crc32fast::hash(&b[0..60]);
        b[60..64].copy_from_slice(&crc.to_le_bytes());
        b
    }

    fn decode(b: &[u8]) -> Self {
        Self {
            major: le_u16(b, 8),
            minor: le_u16(b, 10),
            flags: le_u32(b, 12),
            capture_len: le_u64(b, 16),
            archive_len: le_u64(b, 24),
            stream_count: le_u32(b, 32),
            precision: le_u32(b, 36),
            max_relative_error: f32::from_le_bytes(b[40..44].try_into().expect("4 bytes")),
            capture_crc32: le_u32(b, 44),
            values_rounded: le_u64(b, 48),
            table_crc32: le_u32(b, 56),
        }
    }
}

/// The codecs of each known section, best first, with their parameters. The others
/// (`SUMS`, a newer minor's) go as byte planes of their element size when that is 2, 4
/// or 8 bytes.
fn preferred_codecs(tag: [u8; 8], element_size: u32, precision: Precision) -> Vec<(Codec, u32)> {
    let image = |channels| (Codec::Image, codec::image_codec_param(channels, false));
    match SectionKind::ALL.into_iter().find(|k| k.tag() == tag) {
        Some(SectionKind::ClusterIndex) => vec![(Codec::IndexSteps, 0)],
        Some(SectionKind::Clusters) => match precision {
            Precision::Exact => vec![(Codec::Clusters, 0)],
            Precision::F16 => vec![
                (Codec::Clusters, crate::lossy::DROPPED_BITS),
                (Codec::Clusters, 0),
            ],
        },
        Some(SectionKind::Depth) => vec![image(1)],
        Some(SectionKind::Texture) => {
            vec![(Codec::Image, codec::image_codec_param(3, true)), image(3)]
        }
        Some(SectionKind::Radiance) => vec![(Codec::Radiance, 0), image(3)],
        Some(SectionKind::Normal | SectionKind::Emission) => vec![image(3)],
        Some(SectionKind::SampleCount) => vec![(Codec::Planes, 4)],
        None if matches!(element_size, 2 | 4 | 8) => vec![(Codec::Planes, element_size)],
        None => vec![],
    }
}

/// The sections `RADIANCE` is predicted from, when they come before it (`done`: the
/// sections already coded, in table order, with their bytes).
fn earlier<'a>(done: &[([u8; 8], &'a [u8])]) -> Option<codec::Earlier<'a>> {
    let find = |kind: SectionKind| done.iter().find(|(tag, _)| *tag == kind.tag()).map(|s| s.1);
    Some(codec::Earlier {
        cluster_index: find(SectionKind::ClusterIndex)?,
        clusters: find(SectionKind::Clusters)?,
        emission: find(SectionKind::Emission)?,
    })
}

/// What the encoder records besides the capture.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Provenance {
    pub precision: Precision,
    pub loss: Loss,
    pub sections_left_out: bool,
}

/// Encodes `capture` exactly (its bytes, whatever they are) at zstd `level`.
pub(crate) fn encode_exact(
    capture: &Capture,
    level: i32,
    provenance: Provenance,
) -> Result<Vec<u8>, ArchiveError> {
    let fail = |p: String| ArchiveError::new(capture.path(), ArchiveProblem::Unarchivable(p));
    let bytes = capture.bytes();
    let prelude = capture.prelude();
    let frame_len = prelude.table_offset as usize + capture.sections().len() * ENTRY_LEN;
    check_layout(
        frame_len as u64,
        capture.sections().iter().map(|e| (e.offset, e.length)),
        bytes.len() as u64,
    )
    .map_err(fail)?;
    let geometry = Geometry {
        width: capture.header().width as usize,
        height: capture.header().height as usize,
    };
    let compress = |data: &[u8]| {
        zstd::bulk::compress(data, level)
            .map_err(|e| ArchiveError::new(capture.path(), ArchiveProblem::Io(e)))
    };
    let mut entries = Vec::with_capacity(capture.sections().len() + 1);
    let mut streams = Vec::with_capacity(entries.capacity());
    let frame = &bytes[..frame_len];
    let z = compress(frame)?;
    entries.push(Entry {
        tag: FRAME_TAG,
        codec: Codec::Stored as u32,
        param: 0,
        decoded_len: frame.len() as u64,
        encoded_len: z.len() as u64,
        encoded_crc32: crc32fast::hash(&z),
        decoded_crc32: crc32fast::hash(frame),
    });
    streams.push(z);
    let mut done: Vec<([u8; 8], &[u8])> = Vec::new();
    for e in capture.sections() {
        let section = &bytes[e.offset as usize..(e.offset + e.length) as usize];
        // Candidates in order of preference; where the better one depends on the image
        // (TEXTURE's layers predicted from one another or from their neighbours), both
        // are tried and the smaller kept. A section no codec fits (an index that
        // decreases, in an unverified capture) goes as byte planes or as it is.
        let mut candidates = preferred_codecs(e.tag, e.element_size, provenance.precision);
        candidates.push((Codec::Planes, 4));
        let n_tried = if e.tag == SectionKind::Texture.tag() || e.tag == SectionKind::Radiance.tag()
        {
            2
        } else {
            1
        };
        let mut best: Option<(Codec, u32, Vec<u8>)> = None;
        let context = earlier(&done);
        let applicable = candidates.into_iter().filter_map(|(c, p)| {
            let t = match (c, &context) {
                (Codec::Radiance, Some(earlier)) => codec::radiance_forward(section, earlier),
                _ => codec::forward(c, p, geometry, section),
            };
            t.map(|t| (c, p, t))
        });
        for (c, p, t) in applicable.take(n_tried) {
            let z = compress(&t)?;
            if best.as_ref().is_none_or(|b| z.len() < b.2.len()) {
                best = Some((c, p, z));
            }
        }
        let (codec, param, z) = match best {
            Some(b) => b,
            None => (Codec::Stored, 0, compress(section)?),
        };
        entries.push(Entry {
            tag: e.tag,
            codec: codec as u32,
            param,
            decoded_len: e.length,
            encoded_len: z.len() as u64,
            encoded_crc32: crc32fast::hash(&z),
            decoded_crc32: crc32fast::hash(section),
        });
        streams.push(z);
        done.push((e.tag, section));
    }
    let table: Vec<u8> = entries.iter().flat_map(Entry::encode).collect();
    let archive_len =
        (PRELUDE_LEN + table.len() + streams.iter().map(Vec::len).sum::<usize>()) as u64;
    let p = Prelude {
        major: VERSION_MAJOR,
        minor: VERSION_MINOR,
        flags: if provenance.sections_left_out {
            FLAG_SECTIONS_LEFT_OUT
        } else {
            0
        },
        capture_len: bytes.len() as u64,
        archive_len,
        stream_count: entries.len() as u32,
        precision: provenance.precision.code(),
        max_relative_error: provenance.loss.max_relative_error,
        capture_crc32: crc32fast::hash(bytes),
        values_rounded: provenance.loss.values_rounded,
        table_crc32: crc32fast::hash(&table),
    };
    let mut out = Vec::with_capacity(archive_len as usize);
    out.extend_from_slice(&p.encode());
    out.extend_from_slice(&table);
    for s in &streams {
        out.extend_from_slice(s);
    }
    Ok(out)
}

/// Checks that the frame and the sections tile `0..file_len` with less than 64 bytes
/// of padding before each section, as the capture's writers lay them out: what lets the
/// decoder rebuild the padding as zeros and bounds the decoded size by the streams'.
fn check_layout(
    frame_len: u64,
    sections: impl Iterator<Item = (u64, u64)>,
    file_len: u64,
) -> Result<(), String> {
    let mut ranges: Vec<(u64, u64)> = sections.collect();
    ranges.sort_unstable();
    let mut end = frame_len;
    for (offset, length) in ranges {
        if offset < end || offset - end >= 64 {
            return Err(format!(
                "a section at byte {offset} follows the previous end {end} by other than 0..64 bytes of padding"
            ));
        }
        end = offset
            .checked_add(length)
            .ok_or_else(|| format!("section at {offset} of {length} bytes passes 2^64"))?;
    }
    if end != file_len {
        return Err(format!(
            "the sections end at byte {end}, the capture at {file_len}"
        ));
    }
    Ok(())
}

/// Reads the prelude and the table of an archive, checking their CRCs and that the
/// streams fill the archive exactly.
fn parse_head(bytes: &[u8]) -> Result<(Prelude, Vec<Entry>), ArchiveProblem> {
    let len = bytes.len() as u64;
    if bytes.len() < PRELUDE_LEN {
        return Err(ArchiveProblem::TooShort { len });
    }
    let magic: [u8; 8] = bytes[..8].try_into().expect("8 bytes");
    if magic != MAGIC {
        return Err(ArchiveProblem::BadMagic { found: magic });
    }
    let p = Prelude::decode(&bytes[..PRELUDE_LEN]);
    // The version first: a newer archive is unsupported, never "damaged".
    if p.major != VERSION_MAJOR {
        return Err(ArchiveProblem::UnsupportedVersion {
            major: p.major,
            minor: p.minor,
            reads: VERSION_MAJOR,
        });
    }
    let stored = le_u32(bytes, 60);
    let computed = crc32fast::hash(&bytes[..60]);
    if stored != computed {
        return Err(ArchiveProblem::PreludeChecksum { stored, computed });
    }
    if p.archive_len != len {
        return Err(ArchiveProblem::FileLength {
            declared: p.archive_len,
            actual: len,
        });
    }
    if p.stream_count == 0 || p.stream_count > MAX_STREAMS {
        return Err(ArchiveProblem::OverLimit {
            what: "the stream count",
            value: p.stream_count as u64,
            limit: MAX_STREAMS as u64,
        });
    }
    let table_end = PRELUDE_LEN + p.stream_count as usize * ENTRY_LEN;
    let table = bytes
        .get(PRELUDE_LEN..table_end)
        .ok_or(ArchiveProblem::FileLength {
            declared: table_end as u64,
            actual: len,
        })?;
    let computed = crc32fast::hash(table);
    if computed != p.table_crc32 {
        return Err(ArchiveProblem::TableChecksum {
            stored: p.table_crc32,
            computed,
        });
    }
    let entries: Vec<Entry> = table.chunks_exact(ENTRY_LEN).map(Entry::decode).collect();
    let mut end = table_end as u64;
    for e in &entries {
        end = end
            .checked_add(e.encoded_len)
            .filter(|&end| end <= len)
            .ok_or_else(|| {
                stream_problem(&e.tag, "its compressed bytes pass the end of the archive")
            })?;
    }
    if end != len {
        return Err(ArchiveProblem::Layout(format!(
            "the streams end at byte {end}, the archive at {len}"
        )));
    }
    Ok((p, entries))
}

fn stream_problem(tag: &[u8], problem: impl Into<String>) -> ArchiveProblem {
    ArchiveProblem::Stream {
        tag: tag_name(tag),
        problem: problem.into(),
    }
}

/// What `bytes`' prelude and table say (checked as [`decode`] checks them), without
/// decompressing anything.
pub fn summarize(bytes: &[u8], path: &Path) -> Result<ArchiveSummary, ArchiveError> {
    let (p, entries) = parse_head(bytes).map_err(|e| ArchiveError::new(path, e))?;
    let precision = Precision::from_code(p.precision).ok_or_else(|| {
        ArchiveError::new(
            path,
            ArchiveProblem::Layout(format!("unknown precision code {}", p.precision)),
        )
    })?;
    Ok(ArchiveSummary {
        major: p.major,
        minor: p.minor,
        archive_len: p.archive_len,
        capture_len: p.capture_len,
        capture_crc32: p.capture_crc32,
        precision,
        loss: Loss {
            values_rounded: p.values_rounded,
            max_relative_error: p.max_relative_error,
        },
        sections_left_out: p.flags & FLAG_SECTIONS_LEFT_OUT != 0,
        streams: entries
            .iter()
            .map(|e| StreamSummary {
                tag: tag_name(&e.tag),
                codec: Codec::from_code(e.codec).map_or("unknown", Codec::name),
                decoded_len: e.decoded_len,
                encoded_len: e.encoded_len,
            })
            .collect(),
    })
}

/// Decompresses one stream into exactly `expected` bytes, refusing before any
/// allocation what zstd could not produce from the bytes present.
fn decompress(e: &Entry, z: &[u8], expected: u64) -> Result<Vec<u8>, ArchiveProblem> {
    let computed = crc32fast::hash(z);
    if computed != e.encoded_crc32 {
        return Err(ArchiveProblem::StreamChecksum {
            tag: tag_name(&e.tag),
            which: "compressed",
            stored: e.encoded_crc32,
            computed,
        });
    }
    let most = (z.len() as u64)
        .saturating_mul(ZSTD_MAX_RATIO)
        .saturating_add(1 << 17);
    if expected > most {
        return Err(stream_problem(
            &e.tag,
            format!(
                "declares {expected} bytes from {} compressed bytes, more than zstd can produce (a decompression bomb)",
                z.len()
            ),
        ));
    }
    let out = zstd::bulk::decompress(z, expected as usize)
        .map_err(|err| stream_problem(&e.tag, format!("zstd: {err}")))?;
    if out.len() as u64 != expected {
        return Err(stream_problem(
            &e.tag,
            format!("decompresses to {} bytes, expected {expected}", out.len()),
        ));
    }
    Ok(out)
}

/// The capture's facts the decoder checks the streams against: from the frame (the
/// capture's prelude, its table, and the first fields of its header, which the capture
/// spec fixes: width u32 at byte 64, height u32 at 68, the layer count u64 at 72).
struct CaptureFrame {
    geometry: Geometry,
    n_layers: u64,
    /// (tag, offset, length, crc32) of each section, in table order.
    sections: Vec<([u8; 8], u64, u64, u32)>,
}

fn parse_frame(frame: &[u8], capture_len: u64, n_sections: usize) -> Result<CaptureFrame, String> {
    if frame.len() < 80 || frame[..8] != piaf_format::MAGIC {
        return Err("the frame does not start with a capture's prelude and header".into());
    }
    let major = le_u16(frame, 8);
    if major != piaf_format::VERSION_MAJOR {
        return Err(format!(
            "the archived capture has format major version {major}"
        ));
    }
    let file_len = le_u64(frame, 52);
    if file_len != capture_len {
        return Err(format!(
            "the capture's prelude says {file_len} bytes, the archive's {capture_len}"
        ));
    }
    let table_offset = le_u64(frame, 40);
    let count = le_u32(frame, 36) as usize;
    if count != n_sections
        || table_offset.checked_add((count * ENTRY_LEN) as u64) != Some(frame.len() as u64)
    {
        return Err(format!(
            "the capture's table ({count} sections at byte {table_offset}) is not the end of the frame ({} bytes, {n_sections} section streams)",
            frame.len()
        ));
    }
    let (width, height, n_layers) = (le_u32(frame, 64), le_u32(frame, 68), le_u64(frame, 72));
    let max = piaf_format::MAX_DIMENSION;
    if !(1..=max).contains(&width)
        || !(1..=max).contains(&height)
        || !(1..=piaf_format::MAX_LAYERS as u64).contains(&n_layers)
    {
        return Err(format!(
            "the capture's header says {width}×{height} pixels, {n_layers} layers"
        ));
    }
    let table = &frame[table_offset as usize..];
    let sections = table
        .chunks_exact(ENTRY_LEN)
        .map(|b| {
            (
                b[0..8].try_into().expect("8 bytes"),
                le_u64(b, 24),
                le_u64(b, 32),
                le_u32(b, 40),
            )
        })
        .collect();
    Ok(CaptureFrame {
        geometry: Geometry {
            width: width as usize,
            height: height as usize,
        },
        n_layers,
        sections,
    })
}

/// The length the capture's header implies for a known section, or its bound (`CLUSTERS`).
fn implied_len(tag: [u8; 8], f: &CaptureFrame) -> Option<(u64, bool)> {
    let pixels = (f.geometry.width * f.geometry.height) as u64;
    let kind = SectionKind::ALL.into_iter().find(|k| k.tag() == tag)?;
    let size = kind.element_type().size() as u64;
    Some(match kind {
        SectionKind::ClusterIndex => ((pixels * f.n_layers + 1) * size, true),
        SectionKind::Clusters => (
            pixels * f.n_layers * piaf_format::MAX_CLUSTERS_LIMIT as u64 * size,
            false,
        ),
        SectionKind::Texture => (pixels * f.n_layers * size, true),
        _ => (pixels * size, true),
    })
}

/// Decodes an archive to the bytes of the capture it holds.
pub fn decode(bytes: &[u8], limits: &Limits, path: &Path) -> Result<Vec<u8>, ArchiveError> {
    decode_inner(bytes, limits).map_err(|e| ArchiveError::new(path, e))
}

/// Decodes an archive and opens the capture it holds in memory, named `path`.
pub fn decode_capture(bytes: &[u8], limits: &Limits, path: &Path) -> Result<Capture, ArchiveError> {
    let decoded = decode(bytes, limits, path)?;
    Capture::from_bytes_named(&decoded, path)
        .map_err(|e| ArchiveError::new(path, ArchiveProblem::Capture(e)))
}

fn decode_inner(bytes: &[u8], limits: &Limits) -> Result<Vec<u8>, ArchiveProblem> {
    let (p, entries) = parse_head(bytes)?;
    if Precision::from_code(p.precision).is_none() {
        return Err(ArchiveProblem::Layout(format!(
            "unknown precision code {}",
            p.precision
        )));
    }
    if p.capture_len > limits.max_capture_bytes {
        return Err(ArchiveProblem::OverLimit {
            what: "the decoded capture's size",
            value: p.capture_len,
            limit: limits.max_capture_bytes,
        });
    }
    let frame_entry = entries[0];
    if frame_entry.tag != FRAME_TAG || frame_entry.codec != Codec::Stored as u32 {
        return Err(stream_problem(
            &frame_entry.tag,
            "the first stream is not the capture's frame",
        ));
    }
    if frame_entry.decoded_len > MAX_FRAME_BYTES.min(p.capture_len) {
        return Err(ArchiveProblem::OverLimit {
            what: "the capture's frame",
            value: frame_entry.decoded_len,
            limit: MAX_FRAME_BYTES.min(p.capture_len),
        });
    }
    let mut at = PRELUDE_LEN + entries.len() * ENTRY_LEN;
    let mut next = |e: &Entry| {
        let z = &bytes[at..at + e.encoded_len as usize];
        at += e.encoded_len as usize;
        z
    };
    let frame = decompress(&frame_entry, next(&frame_entry), frame_entry.decoded_len)?;
    check_crc(&frame_entry, &frame)?;
    let f =
        parse_frame(&frame, p.capture_len, entries.len() - 1).map_err(ArchiveProblem::Layout)?;
    // Every stream against the capture's own table and header, before any allocation.
    for (e, &(tag, _, length, crc)) in entries[1..].iter().zip(&f.sections) {
        if e.tag != tag || e.decoded_len != length || e.decoded_crc32 != crc {
            return Err(stream_problem(
                &e.tag,
                format!(
                    "the stream (of {} bytes) is not the capture's section {:?} of {length} bytes",
                    e.decoded_len,
                    tag_name(&tag)
                ),
            ));
        }
        if let Some((implied, exact)) = implied_len(tag, &f)
            && (length > implied || (exact && length != implied))
        {
            return Err(stream_problem(
                &tag,
                format!("{length} bytes, the capture's header implies {implied}"),
            ));
        }
    }
    check_layout(
        frame.len() as u64,
        f.sections.iter().map(|s| (s.1, s.2)),
        p.capture_len,
    )
    .map_err(ArchiveProblem::Layout)?;
    let mut out = Vec::new();
    out.try_reserve_exact(p.capture_len as usize)
        .map_err(|_| ArchiveProblem::Allocation {
            bytes: p.capture_len,
        })?;
    out.resize(p.capture_len as usize, 0);
    out[..frame.len()].copy_from_slice(&frame);
    let mut done: Vec<([u8; 8], std::ops::Range<usize>)> = Vec::new();
    for (e, &(_, offset, length, _)) in entries[1..].iter().zip(&f.sections) {
        let codec = Codec::from_code(e.codec)
            .ok_or_else(|| stream_problem(&e.tag, format!("unknown codec {}", e.codec)))?;
        let expected = codec::transformed_len(codec, e.param, f.geometry, length)
            .map_err(|m| stream_problem(&e.tag, m))?;
        let t = decompress(e, next(e), expected)?;
        let section = match codec {
            Codec::Radiance => {
                let sections: Vec<([u8; 8], &[u8])> = done
                    .iter()
                    .map(|(tag, r)| (*tag, &out[r.clone()]))
                    .collect();
                let context = earlier(&sections).ok_or_else(|| {
                    stream_problem(&e.tag, "predicted from sections that do not come before it")
                })?;
                codec::radiance_inverse(&t, &context)
            }
            _ => codec::inverse(codec, e.param, f.geometry, &t, length as usize),
        }
        .map_err(|m| stream_problem(&e.tag, m))?;
        check_crc(e, &section)?;
        let range = offset as usize..(offset + length) as usize;
        out[range.clone()].copy_from_slice(&section);
        done.push((e.tag, range));
    }
    let computed = crc32fast::hash(&out);
    if computed != p.capture_crc32 {
        return Err(ArchiveProblem::CaptureChecksum {
            stored: p.capture_crc32,
            computed,
        });
    }
    Ok(out)
}

fn check_crc(e: &Entry, decoded: &[u8]) -> Result<(), ArchiveProblem> {
    let computed = crc32fast::hash(decoded);
    if computed != e.decoded_crc32 {
        return Err(ArchiveProblem::StreamChecksum {
            tag: tag_name(&e.tag),
            which: "decoded",
            stored: e.decoded_crc32,
            computed,
        });
    }
    Ok(())
}
