//! The fixed binary layout of a capture: the 64-byte prelude, the 48-byte section-table
//! entries, the section kinds and their element types (`formats/capture.md`, "Layout").
//!
//! Fields are read and written with explicit little-endian conversions, so the layout
//! does not depend on the host. This module does no I/O and no validation beyond
//! decoding fixed-size fields.

use crate::header::CaptureHeader;

/// First eight bytes of every capture.
pub const MAGIC: [u8; 8] = *b"PIAFCAP\0";
/// Readers refuse a newer major version.
pub const VERSION_MAJOR: u16 = 1;
/// Readers accept any minor version of their major.
pub const VERSION_MINOR: u16 = 1;
/// Size of the prelude; the header starts right after it.
pub const PRELUDE_LEN: usize = 64;
/// Size of one section-table entry.
pub const SECTION_ENTRY_LEN: usize = 48;
/// The section table and every section start at a multiple of this.
pub const SECTION_ALIGN: u64 = 64;
/// Most entries a section table may hold.
pub const MAX_SECTIONS: u32 = 256;

/// The fixed prelude at byte 0.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Prelude {
    pub major: u16,
    pub minor: u16,
    pub flags: u32,
    pub header_offset: u64,
    pub header_len: u64,
    pub header_crc32: u32,
    pub section_count: u32,
    pub table_offset: u64,
    pub table_crc32: u32,
    pub file_len: u64,
}

impl Prelude {
    pub(crate) fn encode(&self) -> [u8; PRELUDE_LEN] {
        let mut b = [0u8; PRELUDE_LEN];
        b[0..8].copy_from_slice(&MAGIC);
        b[8..10].copy_from_slice(&self.major.to_le_bytes());
        b[10..12].copy_from_slice(&self.minor.to_le_bytes());
        b[12..16].copy_from_slice(&self.flags.to_le_bytes());
        b[16..24].copy_from_slice(&self.header_offset.to_le_bytes());
        b[24..32].copy_from_slice(&self.header_len.to_le_bytes());
        b[32..36].copy_from_slice(&self.header_crc32.to_le_bytes());
        b[36..40].copy_from_slice(&self.section_count.to_le_bytes());
        b[40..48].copy_from_slice(&self.table_offset.to_le_bytes());
        b[48..52].copy_from_slice(&self.table_crc32.to_le_bytes());
        b[52..60].copy_from_slice(&self.file_len.to_le_bytes());
        let crc = crc32fast::hash(&b[0..60]);
        b[60..64].copy_from_slice(&crc.to_le_bytes());
        b
    }

    /// Decodes the fields after the magic; `b` is exactly the 64 prelude bytes.
    pub(crate) fn decode(b: &[u8; PRELUDE_LEN]) -> Self {
        Self {
            major: le_u16(&b[8..10]),
            minor: le_u16(&b[10..12]),
            flags: le_u32(&b[12..16]),
            header_offset: le_u64(&b[16..24]),
            header_len: le_u64(&b[24..32]),
            header_crc32: le_u32(&b[32..36]),
            section_count: le_u32(&b[36..40]),
            table_offset: le_u64(&b[40..48]),
            table_crc32: le_u32(&b[48..52]),
            file_len: le_u64(&b[52..60]),
        }
    }

    /// CRC-32 stored in the last four bytes and the CRC-32 of bytes 0..60.
    pub(crate) fn stored_and_computed_crc(b: &[u8; PRELUDE_LEN]) -> (u32, u32) {
        (le_u32(&b[60..64]), crc32fast::hash(&b[0..60]))
    }
}

/// One row of the section table.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SectionEntry {
    /// Eight ASCII bytes, zero-padded (see [`SectionKind::tag`]).
    pub tag: [u8; 8],
    /// [`ElementType`] code.
    pub element_type: u32,
    /// Bytes per element.
    pub element_size: u32,
    pub element_count: u64,
    /// From the start of the file; a multiple of [`SECTION_ALIGN`].
    pub offset: u64,
    /// `element_count × element_size`.
    pub length: u64,
    /// CRC-32 (IEEE) of the section's `length` bytes.
    pub crc32: u32,
}

impl SectionEntry {
    pub(crate) fn encode(&self) -> [u8; SECTION_ENTRY_LEN] {
        let mut b = [0u8; SECTION_ENTRY_LEN];
        b[0..8].copy_from_slice(&self.tag);
        b[8..12].copy_from_slice(&self.element_type.to_le_bytes());
        b[12..16].copy_from_slice(&self.element_size.to_le_bytes());
        b[16..24].copy_from_slice(&self.element_count.to_le_bytes());
        b[24..32].copy_from_slice(&self.offset.to_le_bytes());
        b[32..40].copy_from_slice(&self.length.to_le_bytes());
        b[40..44].copy_from_slice(&self.crc32.to_le_bytes());
        // Bytes 44..48 are reserved and zero.
        b
    }

    pub(crate) fn decode(b: &[u8]) -> Self {
        debug_assert_eq!(b.len(), SECTION_ENTRY_LEN);
        Self {
            tag: b[0..8].try_into().expect("entry slice is 48 bytes"),
            element_type: le_u32(&b[8..12]),
            element_size: le_u32(&b[12..16]),
            element_count: le_u64(&b[16..24]),
            offset: le_u64(&b[24..32]),
            length: le_u64(&b[32..40]),
            crc32: le_u32(&b[40..44]),
        }
    }

    /// The tag as text, for messages (`"CLUSTERS"`, `"DEPTH"`).
    pub fn tag_name(&self) -> String {
        tag_name(&self.tag)
    }

    pub fn kind(&self) -> Option<SectionKind> {
        SectionKind::ALL.into_iter().find(|k| k.tag() == self.tag)
    }
}

pub(crate) fn tag_name(tag: &[u8; 8]) -> String {
    let end = tag.iter().position(|&c| c == 0).unwrap_or(8);
    tag[..end]
        .iter()
        .map(|&c| if c.is_ascii_graphic() { c as char } else { '?' })
        .collect()
}

/// What a section's elements are.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ElementType {
    U32 = 1,
    F32 = 2,
    F32x3 = 3,
    ClusterStatistics = 4,
    /// Since 1.1, for the optional `SUMS` section.
    F64 = 5,
}

impl ElementType {
    pub fn code(self) -> u32 {
        self as u32
    }

    pub fn size(self) -> u32 {
        match self {
            ElementType::U32 | ElementType::F32 => 4,
            ElementType::F64 => 8,
            ElementType::F32x3 => 12,
            ElementType::ClusterStatistics => 36,
        }
    }
}

/// Tag of the optional `SUMS` section (since 1.1): the tracer's exact per-pixel sums, so
/// that a render can be resumed or merged bit for bit. Readers that do neither ignore it.
pub const SUMS_TAG: [u8; 8] = *b"SUMS\0\0\0\0";

/// The required sections of format 1.x, in the order writers store them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum SectionKind {
    /// CSR offsets into `CLUSTERS`, one per pixel layer plus one.
    ClusterIndex,
    /// The packed `ClusterStatistics` of every pixel layer.
    Clusters,
    /// Distance from the eye to the first hit, per pixel.
    Depth,
    /// Shading normal of the first hit, per pixel.
    Normal,
    /// Texture buffer T, per pixel layer.
    Texture,
    /// Emission seen directly by the camera, per pixel.
    Emission,
    /// Plain path-traced radiance, per pixel.
    Radiance,
    /// Samples taken, per pixel.
    SampleCount,
}

impl SectionKind {
    pub const ALL: [SectionKind; 8] = [
        SectionKind::ClusterIndex,
        SectionKind::Clusters,
        SectionKind::Depth,
        SectionKind::Normal,
        SectionKind::Texture,
        SectionKind::Emission,
        SectionKind::Radiance,
        SectionKind::SampleCount,
    ];

    pub fn tag(self) -> [u8; 8] {
        match self {
            SectionKind::ClusterIndex => *b"CLINDEX\0",
            SectionKind::Clusters => *b"CLUSTERS",
            SectionKind::Depth => *b"DEPTH\0\0\0",
            SectionKind::Normal => *b"NORMAL\0\0",
            SectionKind::Texture => *b"TEXTURE\0",
            SectionKind::Emission => *b"EMISSION",
            SectionKind::Radiance => *b"RADIANCE",
            SectionKind::SampleCount => *b"SPP\0\0\0\0\0",
        }
    }

    pub fn name(self) -> String {
        tag_name(&self.tag())
    }

    pub fn element_type(self) -> ElementType {
        match self {
            SectionKind::ClusterIndex | SectionKind::SampleCount => ElementType::U32,
            SectionKind::Clusters => ElementType::ClusterStatistics,
            SectionKind::Depth => ElementType::F32,
            SectionKind::Normal
            | SectionKind::Texture
            | SectionKind::Emission
            | SectionKind::Radiance => ElementType::F32x3,
        }
    }

    /// Element count the header implies; `None` for `CLUSTERS`, whose count the index gives.
    pub fn expected_count(self, header: &CaptureHeader) -> Option<u64> {
        let pixels = header.width as u64 * header.height as u64;
        let layers = header.layers.len() as u64;
        match self {
            SectionKind::ClusterIndex => Some(pixels * layers + 1),
            SectionKind::Clusters => None,
            SectionKind::Texture => Some(pixels * layers),
            SectionKind::Depth
            | SectionKind::Normal
            | SectionKind::Emission
            | SectionKind::Radiance
            | SectionKind::SampleCount => Some(pixels),
        }
    }
}

/// `x` rounded up to the next multiple of [`SECTION_ALIGN`].
pub(crate) fn align_up(x: u64) -> u64 {
    x.div_ceil(SECTION_ALIGN) * SECTION_ALIGN
}

fn le_u16(b: &[u8]) -> u16 {
    u16::from_le_bytes(b.try_into().expect("2-byte field"))
}

fn le_u32(b: &[u8]) -> u32 {
    u32::from_le_bytes(b.try_into().expect("4-byte field"))
}

fn le_u64(b: &[u8]) -> u64 {
    u64::from_le_bytes(b.try_into().expect("8-byte field"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn prelude_round_trips_and_checks_itself() {
        let p = Prelude {
            major: 1,
            minor: 2,
            flags: 3,
            header_offset: 64,
            header_len: 100,
            header_crc32: 0xdead_beef,
            section_count: 8,
            table_offset: 192,
            table_crc32: 7,
            file_len: 4096,
        };
        let b = p.encode();
        assert_eq!(&b[0..8], b"PIAFCAP\0");
        assert_eq!(Prelude::decode(&b), p);
        let (stored, computed) = Prelude::stored_and_computed_crc(&b);
        assert_eq!(stored, computed);
    }

    #[test]
    fn entry_round_trips() {
        let e = SectionEntry {
            tag: SectionKind::Clusters.tag(),
            element_type: 4,
            element_size: 36,
            element_count: 10,
            offset: 640,
            length: 360,
            crc32: 99,
        };
        let b = e.encode();
        assert_eq!(SectionEntry::decode(&b), e);
        assert_eq!(e.kind(), Some(SectionKind::Clusters));
        assert_eq!(e.tag_name(), "CLUSTERS");
    }

    #[test]
    fn element_sizes_match_rust_types() {
        assert_eq!(
            ElementType::ClusterStatistics.size() as usize,
            std::mem::size_of::<crate::cluster::ClusterStatistics>()
        );
        assert_eq!(
            ElementType::F32x3.size() as usize,
            std::mem::size_of::<[f32; 3]>()
        );
    }

    #[test]
    fn tags_are_distinct() {
        for a in SectionKind::ALL {
            for b in SectionKind::ALL {
                assert_eq!(a == b, a.tag() == b.tag());
            }
        }
    }
}
