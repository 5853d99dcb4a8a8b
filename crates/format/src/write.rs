//! Encoding a capture: lays out the prelude, header, section table and 64-byte-aligned
//! sections, computes every checksum, and writes the bytes to any `Write` or atomically
//! to a file (temporary file in the target directory, fsync, rename).
//!
//! Nothing here reads a capture back; see [`crate::capture`].

use std::io::{self, Write};
use std::path::Path;

use crate::data::{CaptureData, CaptureParts};
use crate::error::{CaptureError, Problem};
use crate::header::{self, CaptureHeader};
use crate::layout::{
    ElementType, PRELUDE_LEN, Prelude, SECTION_ENTRY_LEN, SectionEntry, SectionKind, VERSION_MAJOR,
    VERSION_MINOR, align_up,
};
use crate::staged::StagedFile;

/// One section's bytes, borrowed from wherever they live (owned data, a mapping, or a
/// render's rows), as consecutive pieces that the file holds one after the other.
#[derive(Debug, Clone)]
pub(crate) struct SectionRef<'a> {
    pub tag: [u8; 8],
    pub element_type: u32,
    pub element_size: u32,
    pub pieces: Vec<&'a [u8]>,
}

impl<'a> SectionRef<'a> {
    pub fn known(kind: SectionKind, bytes: &'a [u8]) -> Self {
        Self::known_in_pieces(kind, vec![bytes])
    }

    pub fn known_in_pieces(kind: SectionKind, pieces: Vec<&'a [u8]>) -> Self {
        let ty: ElementType = kind.element_type();
        Self {
            tag: kind.tag(),
            element_type: ty.code(),
            element_size: ty.size(),
            pieces,
        }
    }

    fn len(&self) -> u64 {
        self.pieces.iter().map(|p| p.len() as u64).sum()
    }

    fn crc32(&self) -> u32 {
        let mut crc = crc32fast::Hasher::new();
        self.pieces.iter().for_each(|p| crc.update(p));
        crc.finalize()
    }
}

/// The sections of `parts` in the order the spec lists them, then any extra sections.
pub(crate) fn sections_of<'a>(parts: &CaptureParts<'a>) -> Vec<SectionRef<'a>> {
    use bytemuck::cast_slice;
    let clusters = parts.clusters.iter().map(|p| cast_slice(p)).collect();
    let mut s = vec![
        SectionRef::known(SectionKind::ClusterIndex, cast_slice(parts.cluster_index)),
        SectionRef::known_in_pieces(SectionKind::Clusters, clusters),
        SectionRef::known(SectionKind::Depth, cast_slice(parts.depth)),
        SectionRef::known(SectionKind::Normal, cast_slice(parts.normal)),
        SectionRef::known(SectionKind::Texture, cast_slice(parts.texture)),
        SectionRef::known(SectionKind::Emission, cast_slice(parts.emission)),
        SectionRef::known(SectionKind::Radiance, cast_slice(parts.radiance)),
        SectionRef::known(SectionKind::SampleCount, cast_slice(parts.sample_count)),
    ];
    s.extend(parts.extra_sections.iter().map(|e| SectionRef {
        tag: e.tag,
        element_type: e.element_type,
        element_size: e.element_size,
        pieces: vec![e.bytes],
    }));
    s
}

/// The CRC-32 of each of `sections`, in order.
pub(crate) fn checksums(sections: &[SectionRef<'_>]) -> Vec<u32> {
    sections.iter().map(SectionRef::crc32).collect()
}

/// `check()` (what `--verify` checks besides the checksums) and [`checksums`] of
/// `sections`, side by side on two threads: each reads every cluster, and at 1024²,
/// 16 spp they take 0.1 s and 0.05 s. An error of `check` comes first.
pub(crate) fn checked_checksums(
    sections: &[SectionRef<'_>],
    check: impl FnOnce() -> Result<(), String>,
) -> Result<Vec<u32>, String> {
    let (checked, crcs) = std::thread::scope(|scope| {
        let crcs = scope.spawn(|| checksums(sections));
        (check(), crcs.join())
    });
    checked?;
    Ok(crcs.unwrap_or_else(|panic| std::panic::resume_unwind(panic)))
}

/// Writes a complete capture of `header` and `sections` (whose CRC-32s are `crcs`,
/// [`checksums`]) to `w`; returns the bytes written.
pub(crate) fn encode(
    header: &CaptureHeader,
    sections: &[SectionRef<'_>],
    crcs: &[u32],
    w: &mut impl Write,
) -> io::Result<u64> {
    let header_bytes = header::encode(header);
    let header_offset = PRELUDE_LEN as u64;
    let table_offset = align_up(header_offset + header_bytes.len() as u64);
    let table_len = (sections.len() * SECTION_ENTRY_LEN) as u64;

    let mut entries = Vec::with_capacity(sections.len());
    let mut pos = align_up(table_offset + table_len);
    let mut file_len = table_offset + table_len;
    for (s, &crc32) in sections.iter().zip(crcs) {
        let length = s.len();
        debug_assert_eq!(length % s.element_size.max(1) as u64, 0);
        entries.push(SectionEntry {
            tag: s.tag,
            element_type: s.element_type,
            element_size: s.element_size,
            element_count: length / s.element_size.max(1) as u64,
            offset: pos,
            length,
            crc32,
        });
        file_len = pos + length;
        pos = align_up(file_len);
    }
    let table: Vec<u8> = entries.iter().flat_map(|e| e.encode()).collect();
    let prelude = Prelude {
        major: VERSION_MAJOR,
        minor: VERSION_MINOR,
        flags: 0,
        header_offset,
        header_len: header_bytes.len() as u64,
        header_crc32: crc32fast::hash(&header_bytes),
        section_count: sections.len() as u32,
        table_offset,
        table_crc32: crc32fast::hash(&table),
        file_len,
    };

    let mut at = 0u64;
    let mut put = |w: &mut dyn Write, offset: u64, pieces: &[&[u8]]| -> io::Result<()> {
        debug_assert!(offset >= at, "sections are laid out in increasing order");
        io::copy(&mut io::repeat(0).take(offset - at), w)?;
        at = offset;
        for p in pieces {
            w.write_all(p)?;
            at += p.len() as u64;
        }
        Ok(())
    };
    put(w, 0, &[&prelude.encode()])?;
    put(w, header_offset, &[&header_bytes])?;
    put(w, table_offset, &[&table])?;
    for (e, s) in entries.iter().zip(sections) {
        put(w, e.offset, &s.pieces)?;
    }
    Ok(file_len)
}

use io::Read as _;

/// Stages a capture for `path`: the bytes go to a temporary file in the same directory,
/// synced, which [`StagedFile::commit`] renames over `path`. An interrupted or failed
/// write leaves any earlier file of that name untouched.
pub(crate) fn stage(
    path: &Path,
    header: &CaptureHeader,
    sections: &[SectionRef<'_>],
    crcs: &[u32],
) -> Result<StagedFile, CaptureError> {
    let fail = |e: io::Error| CaptureError::new(path, Problem::Io(e));
    let mut staged = StagedFile::new(path).map_err(fail)?;
    {
        let mut w = io::BufWriter::with_capacity(1 << 20, staged.file());
        encode(header, sections, crcs, &mut w).map_err(fail)?;
        w.flush().map_err(fail)?;
    }
    staged.sync().map_err(fail)?;
    Ok(staged)
}

impl CaptureParts<'_> {
    /// The capture as bytes, exactly as [`CaptureParts::write_atomic`] writes it.
    pub fn to_bytes(&self) -> Result<Vec<u8>, CaptureError> {
        self.check_consistent()
            .map_err(|e| CaptureError::new(Path::new("<memory>"), Problem::Inconsistent(e)))?;
        let mut out = Vec::new();
        let sections = sections_of(self);
        encode(self.header, &sections, &checksums(&sections), &mut out)
            .expect("writing to a Vec cannot fail");
        Ok(out)
    }

    /// Verifies the parts ([`CaptureParts::verify`]: what `--verify` would check of the
    /// file), then writes them to `path` atomically. A capture that breaks an invariant
    /// is refused before anything is written, so no earlier file of that name is
    /// replaced by one that its own verify rejects.
    pub fn write_atomic(&self, path: &Path) -> Result<(), CaptureError> {
        self.stage(path)?
            .commit()
            .map_err(|e| CaptureError::new(path, Problem::Io(e)))
    }

    /// Verifies the parts like [`CaptureParts::write_atomic`], then stages them for
    /// `path` (see [`StagedFile`]): nothing at `path` changes until the staged file is
    /// committed, and nothing is staged that `--verify` would reject.
    pub fn stage(&self, path: &Path) -> Result<StagedFile, CaptureError> {
        let sections = sections_of(self);
        let crcs = checked_checksums(&sections, || self.verify())
            .map_err(|e| CaptureError::new(path, Problem::Inconsistent(e)))?;
        stage(path, self.header, &sections, &crcs)
    }
}

impl CaptureData {
    /// The capture as bytes, exactly as [`CaptureData::write_atomic`] writes it.
    pub fn to_bytes(&self) -> Result<Vec<u8>, CaptureError> {
        self.parts().to_bytes()
    }

    /// [`CaptureParts::write_atomic`] of this data.
    pub fn write_atomic(&self, path: &Path) -> Result<(), CaptureError> {
        self.parts().write_atomic(path)
    }

    /// [`CaptureParts::stage`] of this data.
    pub fn stage(&self, path: &Path) -> Result<StagedFile, CaptureError> {
        self.parts().stage(path)
    }
}
