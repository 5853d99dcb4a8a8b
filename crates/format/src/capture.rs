//! `Capture`: a capture file opened for reading, memory-mapped (read-only or
//! copy-on-write) or read into memory, validated at open, with each section viewed as a
//! typed slice without copying.
//!
//! Opening is O(1) in the file size and checks everything that makes the views safe to
//! index (magic, version, checksums of prelude, header and table, section bounds,
//! alignment, padding, element types and counts, the ends of the cluster index). It
//! does not read the sections: their CRCs, the steps of the cluster index and the
//! cluster invariants are checked on request by [`Capture::verify`].

use std::fs::File;
use std::ops::Range;
use std::path::{Path, PathBuf};

use bytemuck::Pod;
use memmap2::{Mmap, MmapMut, MmapOptions};

use crate::cluster::ClusterStatistics;
use crate::data::{CaptureData, CaptureParts, ExtraSection};
use crate::error::{CaptureError, Problem};
use crate::header::{self, CaptureHeader, MAX_HEADER_BYTES};
use crate::invariants::{Views, check_cluster_index, check_index_ends, check_invariants};
use crate::layout::{
    MAGIC, MAX_SECTIONS, PRELUDE_LEN, Prelude, SECTION_ALIGN, SECTION_ENTRY_LEN, SectionEntry,
    SectionKind, VERSION_MAJOR, VERSION_MINOR,
};
use crate::staged::StagedFile;
use crate::write::{self, SectionRef};

#[cfg(target_endian = "big")]
compile_error!(
    "piaf captures are little-endian and viewed in place; big-endian hosts are not supported"
);

/// How [`Capture::open_with`] holds the file's bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OpenMode {
    /// Shared read-only mapping: O(1) open, pages loaded on demand.
    ReadOnly,
    /// Private copy-on-write mapping: [`Capture::clusters_mut`] may flip outlier bits in
    /// memory; writes never reach the file.
    CopyOnWrite,
    /// Read the whole file into memory (the fallback where mapping is unwanted).
    InMemory,
}

enum Backing {
    ReadOnly(Mmap),
    CopyOnWrite(MmapMut),
    /// `u64` words so that the bytes are 8-byte aligned; the `usize` is the byte length.
    Memory(Vec<u64>, usize),
}

impl Backing {
    fn bytes(&self) -> &[u8] {
        match self {
            Backing::ReadOnly(m) => m,
            Backing::CopyOnWrite(m) => m,
            Backing::Memory(words, len) => &bytemuck::cast_slice(words)[..*len],
        }
    }

    fn bytes_mut(&mut self) -> Option<&mut [u8]> {
        match self {
            Backing::ReadOnly(_) => None,
            Backing::CopyOnWrite(m) => Some(m),
            Backing::Memory(words, len) => Some(&mut bytemuck::cast_slice_mut(words)[..*len]),
        }
    }

    fn from_bytes(bytes: &[u8]) -> Self {
        let mut words = vec![0u64; bytes.len().div_ceil(8)];
        bytemuck::cast_slice_mut::<u64, u8>(&mut words)[..bytes.len()].copy_from_slice(bytes);
        Backing::Memory(words, bytes.len())
    }
}

/// An opened, validated capture.
pub struct Capture {
    path: PathBuf,
    backing: Backing,
    prelude: Prelude,
    header: CaptureHeader,
    sections: Vec<SectionEntry>,
    /// Byte range of each known section, indexed like [`SectionKind::ALL`].
    known: [Range<usize>; SectionKind::ALL.len()],
    /// Noise removal's keep shares ([`Capture::keep_shares`]): in memory only.
    keep_shares: Option<Vec<f32>>,
}

impl std::fmt::Debug for Capture {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Capture")
            .field("path", &self.path)
            .field("header", &self.header)
            .field("sections", &self.sections)
            .finish_non_exhaustive()
    }
}

impl Capture {
    /// Maps `path` read-only and validates it.
    pub fn open(path: &Path) -> Result<Capture, CaptureError> {
        Self::open_with(path, OpenMode::ReadOnly)
    }

    /// Maps `path` copy-on-write: outlier bits can be flipped in memory, never in the file.
    pub fn open_copy_on_write(path: &Path) -> Result<Capture, CaptureError> {
        Self::open_with(path, OpenMode::CopyOnWrite)
    }

    pub fn open_with(path: &Path, mode: OpenMode) -> Result<Capture, CaptureError> {
        let io = |e| CaptureError::new(path, Problem::Io(e));
        // A device or FIFO is no capture: reading `/dev/zero` into memory would never end,
        // and opening a FIFO blocks until some writer appears.
        let meta = std::fs::metadata(path).map_err(io)?;
        if !meta.is_file() {
            return Err(CaptureError::new(path, Problem::NotARegularFile));
        }
        let backing = match mode {
            OpenMode::InMemory => Backing::from_bytes(&std::fs::read(path).map_err(io)?),
            OpenMode::ReadOnly | OpenMode::CopyOnWrite => {
                let file = File::open(path).map_err(io)?;
                let len = file.metadata().map_err(io)?.len();
                if len < PRELUDE_LEN as u64 {
                    return Err(CaptureError::new(path, Problem::TooShort { len }));
                }
                map_file(&file, mode).map_err(io)?
            }
        };
        Self::validate(path.to_path_buf(), backing)
    }

    /// Validates a capture held in `bytes` (copied into aligned memory).
    pub fn from_bytes(bytes: &[u8]) -> Result<Capture, CaptureError> {
        Self::validate(PathBuf::from("<memory>"), Backing::from_bytes(bytes))
    }

    /// [`Capture::from_bytes`] for bytes that stand for the file `path` (a capture
    /// decoded from an archive), so that errors and [`Capture::path`] name it.
    pub fn from_bytes_named(bytes: &[u8], path: &Path) -> Result<Capture, CaptureError> {
        Self::validate(path.to_path_buf(), Backing::from_bytes(bytes))
    }

    /// Encodes `data` and opens the result in memory.
    pub fn from_data(data: &CaptureData) -> Result<Capture, CaptureError> {
        Self::from_parts(&data.parts())
    }

    /// Encodes `parts` and opens the result in memory.
    pub fn from_parts(parts: &CaptureParts<'_>) -> Result<Capture, CaptureError> {
        Self::from_bytes(&parts.to_bytes()?)
    }

    fn validate(path: PathBuf, backing: Backing) -> Result<Capture, CaptureError> {
        match parse(backing.bytes()) {
            Ok((prelude, header, sections, known)) => Ok(Capture {
                path,
                backing,
                prelude,
                header,
                sections,
                known,
                keep_shares: None,
            }),
            Err(problem) => Err(CaptureError::new(&path, problem)),
        }
    }

    /// The file this capture was opened from (`<memory>` otherwise).
    pub fn path(&self) -> &Path {
        &self.path
    }

    pub fn header(&self) -> &CaptureHeader {
        &self.header
    }

    pub fn prelude(&self) -> &Prelude {
        &self.prelude
    }

    /// The section table, in file order, including kinds this build does not know.
    pub fn sections(&self) -> &[SectionEntry] {
        &self.sections
    }

    /// Total size of the file in bytes.
    pub fn file_len(&self) -> u64 {
        self.backing.bytes().len() as u64
    }

    /// The whole file's bytes.
    pub fn bytes(&self) -> &[u8] {
        self.backing.bytes()
    }

    fn view<T: Pod>(&self, kind: SectionKind) -> &[T] {
        let range = self.known[kind_slot(kind)].clone();
        bytemuck::try_cast_slice(&self.backing.bytes()[range])
            .expect("validated at open: sections are 64-byte aligned whole elements")
    }

    /// The bytes of the first section tagged `tag` that this build has no typed view of
    /// (such as the optional `SUMS`), if there is one.
    pub fn extra_section(&self, tag: [u8; 8]) -> Option<&[u8]> {
        let e = self
            .sections
            .iter()
            .find(|e| e.tag == tag && e.kind().is_none())?;
        Some(&self.backing.bytes()[e.offset as usize..(e.offset + e.length) as usize])
    }

    /// CSR offsets into [`Capture::clusters`], `n_layers × n_pixels + 1` entries.
    pub fn cluster_index(&self) -> &[u32] {
        self.view(SectionKind::ClusterIndex)
    }

    /// Every cluster of every pixel layer, layer-major.
    pub fn clusters(&self) -> &[ClusterStatistics] {
        self.view(SectionKind::Clusters)
    }

    /// Writable clusters (outlier bits), for copy-on-write and in-memory captures; `None`
    /// for a read-only mapping.
    pub fn clusters_mut(&mut self) -> Option<&mut [ClusterStatistics]> {
        let range = self.known[kind_slot(SectionKind::Clusters)].clone();
        let bytes = self.backing.bytes_mut()?;
        Some(
            bytemuck::try_cast_slice_mut(&mut bytes[range])
                .expect("validated at open: sections are 64-byte aligned whole elements"),
        )
    }

    /// The share of its light each cluster keeps, indexed like [`Capture::clusters`],
    /// where noise removal kept some outliers in part (`piaf_rejection`'s graded
    /// thresholds): 1 for a cluster without the outlier bit, 0 for one flagged outright,
    /// between for one kept in part (whose bit is set). `None`: every flagged cluster is
    /// dropped whole. Held in memory beside the clusters, never written: a file keeps
    /// the bit alone, and a capture opened from it has none.
    pub fn keep_shares(&self) -> Option<&[f32]> {
        self.keep_shares.as_deref()
    }

    /// Sets (or with `None` clears) [`Capture::keep_shares`]. `shares` must have one
    /// value in 0..=1 per cluster, 1 exactly where the cluster's outlier bit is clear.
    pub fn set_keep_shares(&mut self, shares: Option<Vec<f32>>) {
        if let Some(s) = &shares {
            assert_eq!(s.len(), self.clusters().len(), "one keep share per cluster");
        }
        self.keep_shares = shares;
    }

    /// Index range into [`Capture::clusters`] of pixel `pixel_idx` in `layer`. Always in
    /// bounds: in a capture whose index is damaged (which `verify` reports) the range is
    /// clamped to the clusters that exist.
    pub fn cluster_range(&self, layer: usize, pixel_idx: usize) -> Range<usize> {
        let index = self.cluster_index();
        let n = self.clusters().len();
        let i = layer * self.header.n_pixels() + pixel_idx;
        let start = (index[i] as usize).min(n);
        let end = (index[i + 1] as usize).clamp(start, n);
        start..end
    }

    /// The clusters of one layer, for loops that look up many pixels: the slices are
    /// taken once instead of at every lookup.
    pub fn layer_clusters(&self, layer: usize) -> LayerClusters<'_> {
        let n = self.header.n_pixels();
        LayerClusters {
            clusters: self.clusters(),
            index: &self.cluster_index()[layer * n..=(layer + 1) * n],
        }
    }

    /// The clusters of pixel `pixel_idx` in `layer`, darkest first.
    pub fn clusters_of(&self, layer: usize, pixel_idx: usize) -> &[ClusterStatistics] {
        &self.clusters()[self.cluster_range(layer, pixel_idx)]
    }

    pub fn depth(&self) -> &[f32] {
        self.view(SectionKind::Depth)
    }

    pub fn normal(&self) -> &[[f32; 3]] {
        self.view(SectionKind::Normal)
    }

    /// Texture buffers T of all layers, layer-major.
    pub fn texture(&self) -> &[[f32; 3]] {
        self.view(SectionKind::Texture)
    }

    /// Texture buffer T of one layer, per pixel.
    pub fn texture_of_layer(&self, layer: usize) -> &[[f32; 3]] {
        let n = self.header.n_pixels();
        &self.texture()[layer * n..(layer + 1) * n]
    }

    pub fn emission(&self) -> &[[f32; 3]] {
        self.view(SectionKind::Emission)
    }

    pub fn radiance(&self) -> &[[f32; 3]] {
        self.view(SectionKind::Radiance)
    }

    pub fn sample_count(&self) -> &[u32] {
        self.view(SectionKind::SampleCount)
    }

    fn section_refs(&self) -> Vec<SectionRef<'_>> {
        let bytes = self.backing.bytes();
        let mut refs: Vec<SectionRef<'_>> = SectionKind::ALL
            .iter()
            .map(|&k| SectionRef::known(k, &bytes[self.known[kind_slot(k)].clone()]))
            .collect();
        refs.extend(
            self.sections
                .iter()
                .filter(|e| e.kind().is_none())
                .map(|e| SectionRef {
                    tag: e.tag,
                    element_type: e.element_type,
                    element_size: e.element_size,
                    pieces: vec![&bytes[e.offset as usize..(e.offset + e.length) as usize]],
                }),
        );
        refs
    }

    /// Writes the capture as it is now in memory (e.g. with outlier bits set) to `path`
    /// atomically, with fresh checksums. `path` must not be the file this capture maps.
    pub fn write_atomic(&self, path: &Path, header: &CaptureHeader) -> Result<(), CaptureError> {
        self.stage(path, header)?
            .commit()
            .map_err(|e| CaptureError::new(path, Problem::Io(e)))
    }

    /// [`Capture::write_atomic`] up to the rename: nothing at `path` changes until the
    /// staged file is committed.
    pub fn stage(&self, path: &Path, header: &CaptureHeader) -> Result<StagedFile, CaptureError> {
        header
            .check()
            .map_err(|e| CaptureError::new(path, Problem::Inconsistent(e.to_string())))?;
        if header.width != self.header.width
            || header.height != self.header.height
            || header.layers.len() != self.header.layers.len()
        {
            return Err(CaptureError::new(
                path,
                Problem::Inconsistent("a new header must keep the image size and layers".into()),
            ));
        }
        // The capture was opened without `verify`, perhaps: what is written must pass it.
        let sections = self.section_refs();
        let crcs = write::checked_checksums(&sections, || {
            check_cluster_index(
                self.cluster_index(),
                self.clusters().len(),
                header.max_clusters,
            )
            .and_then(|()| check_invariants(&self.views(header)))
        })
        .map_err(|e| CaptureError::new(path, Problem::Inconsistent(e)))?;
        write::stage(path, header, &sections, &crcs)
    }

    /// Every section's view, with `header` (this capture's, or one about to be written).
    pub(crate) fn views<'a>(&'a self, header: &'a CaptureHeader) -> Views<'a> {
        Views {
            header,
            cluster_index: self.cluster_index(),
            clusters: vec![self.clusters()],
            sample_count: self.sample_count(),
            depth: self.depth(),
            normal: self.normal(),
            texture: self.texture(),
            emission: self.emission(),
            radiance: self.radiance(),
        }
    }

    /// An owned copy of every section.
    pub fn to_data(&self) -> CaptureData {
        let bytes = self.backing.bytes();
        CaptureData {
            header: self.header.clone(),
            cluster_index: self.cluster_index().to_vec(),
            clusters: self.clusters().to_vec(),
            depth: self.depth().to_vec(),
            normal: self.normal().to_vec(),
            texture: self.texture().to_vec(),
            emission: self.emission().to_vec(),
            radiance: self.radiance().to_vec(),
            sample_count: self.sample_count().to_vec(),
            extra_sections: self
                .sections
                .iter()
                .filter(|e| e.kind().is_none())
                .map(|e| ExtraSection {
                    tag: e.tag,
                    element_type: e.element_type,
                    element_size: e.element_size,
                    bytes: bytes[e.offset as usize..(e.offset + e.length) as usize].to_vec(),
                })
                .collect(),
        }
    }

    pub(crate) fn error(&self, problem: Problem) -> CaptureError {
        CaptureError::new(&self.path, problem)
    }
}

/// The one place that maps a file.
fn map_file(file: &File, mode: OpenMode) -> std::io::Result<Backing> {
    // SAFETY: a mapping is only sound while nobody truncates or rewrites the file under
    // it. piaf's own writers never do (they write a new file and rename it over the old
    // name, which leaves existing mappings of the old inode intact); another process
    // that truncates the file can still cause SIGBUS on access, which the spec documents
    // ("Mapping and concurrent writers"). All bytes are validated before they are viewed.
    unsafe {
        match mode {
            OpenMode::ReadOnly => Ok(Backing::ReadOnly(Mmap::map(file)?)),
            OpenMode::CopyOnWrite => Ok(Backing::CopyOnWrite(MmapOptions::new().map_copy(file)?)),
            OpenMode::InMemory => unreachable!("in-memory captures are read, not mapped"),
        }
    }
}

fn kind_slot(kind: SectionKind) -> usize {
    SectionKind::ALL
        .iter()
        .position(|&k| k == kind)
        .expect("every kind is in SectionKind::ALL")
}

type Parsed = (
    Prelude,
    CaptureHeader,
    Vec<SectionEntry>,
    [Range<usize>; SectionKind::ALL.len()],
);

/// Validates the structure of a capture (everything but section CRCs and cluster
/// invariants) without reading the large sections. Each step checks what the next one
/// relies on, in the order of the file: the prelude locates the header and the section
/// table, the table locates the sections.
fn parse(bytes: &[u8]) -> Result<Parsed, Problem> {
    let prelude = read_prelude(bytes)?;
    let (header, header_range) = read_header(bytes, &prelude)?;
    let (sections, table_range) = read_section_table(bytes, &prelude, &header_range)?;
    check_section_spans(bytes, &sections, table_range.end as u64)?;
    let ranges = known_section_ranges(&sections, &header)?;
    check_cluster_index_ends(bytes, &ranges)?;
    Ok((prelude, header, sections, ranges))
}

/// The prelude: magic, version, its checksum and the file length it declares.
fn read_prelude(bytes: &[u8]) -> Result<Prelude, Problem> {
    let file_len = bytes.len() as u64;
    let prelude_bytes: &[u8; PRELUDE_LEN] = bytes
        .get(..PRELUDE_LEN)
        .and_then(|b| b.try_into().ok())
        .ok_or(Problem::TooShort { len: file_len })?;
    let magic: [u8; 8] = prelude_bytes[..8].try_into().expect("8 bytes");
    if magic != MAGIC {
        return Err(Problem::BadMagic { found: magic });
    }
    let prelude = Prelude::decode(prelude_bytes);
    // The version is read before the checksum: a newer major may lay its prelude out
    // differently, and deserves "unsupported" rather than "damaged".
    if prelude.major != VERSION_MAJOR {
        return Err(Problem::UnsupportedVersion {
            major: prelude.major,
            minor: prelude.minor,
        });
    }
    let (stored, computed) = Prelude::stored_and_computed_crc(prelude_bytes);
    if stored != computed {
        return Err(Problem::PreludeChecksum { stored, computed });
    }
    if prelude.file_len != file_len {
        return Err(Problem::FileLength {
            declared: prelude.file_len,
            actual: file_len,
        });
    }

    Ok(prelude)
}

/// The header: where the prelude puts it, its checksum, its decode and range checks.
fn read_header(bytes: &[u8], prelude: &Prelude) -> Result<(CaptureHeader, Range<usize>), Problem> {
    let file_len = bytes.len() as u64;
    let header_end = prelude.header_offset.checked_add(prelude.header_len);
    let header_range = match header_end {
        Some(end)
            if prelude.header_offset == PRELUDE_LEN as u64
                && prelude.header_len <= MAX_HEADER_BYTES as u64
                && end <= file_len =>
        {
            prelude.header_offset as usize..end as usize
        }
        _ => {
            return Err(Problem::HeaderBounds {
                start: prelude.header_offset,
                end: header_end.unwrap_or(u64::MAX),
                max: MAX_HEADER_BYTES,
            });
        }
    };
    let header_bytes = &bytes[header_range.clone()];
    let computed = crc32fast::hash(header_bytes);
    if computed != prelude.header_crc32 {
        return Err(Problem::HeaderChecksum {
            stored: prelude.header_crc32,
            computed,
        });
    }
    let (header, used) = header::decode(header_bytes).map_err(Problem::HeaderDecode)?;
    // A newer minor may append header fields; this build's minor may not.
    let newer_minor = prelude.minor > VERSION_MINOR;
    if used != header_bytes.len() && !newer_minor {
        return Err(Problem::HeaderTrailingBytes {
            extra: header_bytes.len() - used,
            major: prelude.major,
            minor: prelude.minor,
        });
    }
    header.check()?;
    Ok((header, header_range))
}

/// The section table: where the prelude puts it (after the header), its checksum, zero
/// padding before it, and its entries.
fn read_section_table(
    bytes: &[u8],
    prelude: &Prelude,
    header_range: &Range<usize>,
) -> Result<(Vec<SectionEntry>, Range<usize>), Problem> {
    let file_len = bytes.len() as u64;
    let table_len = prelude.section_count as u64 * SECTION_ENTRY_LEN as u64;
    let table_end = prelude.table_offset.checked_add(table_len);
    let table_range = match table_end {
        Some(end)
            if prelude.section_count <= MAX_SECTIONS
                && prelude.table_offset.is_multiple_of(SECTION_ALIGN)
                && prelude.table_offset >= header_range.end as u64
                && end <= file_len =>
        {
            prelude.table_offset as usize..end as usize
        }
        _ => {
            return Err(Problem::TableBounds {
                offset: prelude.table_offset,
                count: prelude.section_count,
                file_len,
            });
        }
    };
    let table_bytes = &bytes[table_range.clone()];
    let computed = crc32fast::hash(table_bytes);
    if computed != prelude.table_crc32 {
        return Err(Problem::TableChecksum {
            stored: prelude.table_crc32,
            computed,
        });
    }
    check_zero(bytes, header_range.end, table_range.start, "section table")?;
    let sections: Vec<SectionEntry> = table_bytes
        .chunks_exact(SECTION_ENTRY_LEN)
        .map(SectionEntry::decode)
        .collect();
    Ok((sections, table_range))
}

/// Every section: aligned, whole elements, inside the file, not overlapping anything
/// (the table, which ends at `table_end`, or another section), zero padding between,
/// and the last one ending the file.
fn check_section_spans(
    bytes: &[u8],
    sections: &[SectionEntry],
    table_end: u64,
) -> Result<(), Problem> {
    let file_len = bytes.len() as u64;
    let mut spans: Vec<(u64, u64, String)> = Vec::with_capacity(sections.len());
    for e in sections {
        let tag = e.tag_name();
        if !e.offset.is_multiple_of(SECTION_ALIGN) {
            return Err(Problem::SectionMisaligned {
                tag,
                offset: e.offset,
            });
        }
        let whole = (e.element_count)
            .checked_mul(e.element_size as u64)
            .is_some_and(|n| n == e.length);
        if !whole || e.element_size == 0 {
            return Err(Problem::SectionLength {
                tag,
                count: e.element_count,
                size: e.element_size,
                length: e.length,
            });
        }
        let end = e
            .offset
            .checked_add(e.length)
            .filter(|&end| end <= file_len);
        let Some(end) = end else {
            return Err(Problem::SectionOutOfBounds {
                tag,
                start: e.offset,
                end: e.offset.saturating_add(e.length),
                file_len,
            });
        };
        spans.push((e.offset, end, tag));
    }
    spans.sort_by_key(|s| (s.0, s.1));
    let mut prev_end = table_end;
    let mut prev_tag = "section table".to_string();
    for (start, end, tag) in &spans {
        if *start < prev_end {
            return Err(Problem::SectionOverlap {
                first: prev_tag,
                second: tag.clone(),
            });
        }
        check_zero(bytes, prev_end as usize, *start as usize, tag)?;
        prev_end = *end;
        prev_tag = tag.clone();
    }
    if prev_end != file_len {
        return Err(Problem::FileLength {
            declared: prev_end,
            actual: file_len,
        });
    }
    Ok(())
}

/// Known sections: right type and count, each exactly once; their byte ranges in
/// [`SectionKind::ALL`] order.
fn known_section_ranges(
    sections: &[SectionEntry],
    header: &CaptureHeader,
) -> Result<[Range<usize>; SectionKind::ALL.len()], Problem> {
    let mut known: [Option<Range<usize>>; SectionKind::ALL.len()] = Default::default();
    for e in sections {
        let Some(kind) = e.kind() else { continue };
        let tag = e.tag_name();
        let ty = kind.element_type();
        if e.element_type != ty.code() || e.element_size != ty.size() {
            return Err(Problem::SectionType {
                tag,
                expected: ty.code(),
                expected_size: ty.size(),
                found: e.element_type,
                found_size: e.element_size,
            });
        }
        if let Some(expected) = kind.expected_count(header)
            && expected != e.element_count
        {
            return Err(Problem::SectionCount {
                tag,
                expected,
                found: e.element_count,
            });
        }
        let slot = &mut known[kind_slot(kind)];
        if slot.is_some() {
            return Err(Problem::DuplicateSection { tag });
        }
        *slot = Some(e.offset as usize..(e.offset + e.length) as usize);
    }
    let mut ranges: [Range<usize>; SectionKind::ALL.len()] = Default::default();
    for (kind, (slot, range)) in SectionKind::ALL
        .iter()
        .zip(known.into_iter().zip(&mut ranges))
    {
        *range = slot.ok_or(Problem::MissingSection { tag: kind.name() })?;
    }
    Ok(ranges)
}

/// The cluster index: its ends are checked here, in O(1); the steps between them by
/// `verify`. `cluster_range` clamps, so a damaged step gives a wrong slice, never an
/// out-of-bounds one.
fn check_cluster_index_ends(
    bytes: &[u8],
    ranges: &[Range<usize>; SectionKind::ALL.len()],
) -> Result<(), Problem> {
    let index: &[u32] = bytemuck::try_cast_slice(&bytes[ranges[0].clone()])
        .expect("aligned, whole u32 elements (checked above)");
    let n_clusters = ranges[1].len() / std::mem::size_of::<ClusterStatistics>();
    check_index_ends(index, n_clusters).map_err(Problem::ClusterIndex)?;
    Ok(())
}

fn check_zero(bytes: &[u8], start: usize, end: usize, before: &str) -> Result<(), Problem> {
    match bytes[start..end].iter().position(|&b| b != 0) {
        None => Ok(()),
        Some(i) => Err(Problem::PaddingNotZero {
            tag: before.to_string(),
            offset: (start + i) as u64,
            value: bytes[start + i],
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::example::tiny_capture;

    #[cfg(unix)]
    #[test]
    fn devices_and_folders_are_not_captures() {
        for mode in [
            OpenMode::InMemory,
            OpenMode::ReadOnly,
            OpenMode::CopyOnWrite,
        ] {
            for path in ["/dev/zero", "/"] {
                let err = Capture::open_with(Path::new(path), mode).unwrap_err();
                assert!(matches!(err.problem, Problem::NotARegularFile), "{err}");
            }
        }
    }

    /// A decreasing index step, copied out of an unverified capture, made
    /// `CaptureData::clusters_of` slice backwards (a panic).
    #[test]
    fn clusters_of_a_damaged_index_is_a_wrong_slice_not_a_panic() {
        let mut data = tiny_capture();
        data.cluster_index[1] = 6;
        let bytes = {
            // `to_bytes` refuses an inconsistent index: damage the encoded bytes instead.
            let good = tiny_capture().to_bytes().unwrap();
            let c = Capture::from_bytes(&good).unwrap();
            let e = c
                .sections()
                .iter()
                .find(|e| e.kind() == Some(SectionKind::ClusterIndex))
                .unwrap();
            let mut b = good.clone();
            let at = e.offset as usize + 4;
            b[at..at + 4].copy_from_slice(&6u32.to_le_bytes());
            b
        };
        let copy = Capture::from_bytes(&bytes).unwrap().to_data();
        assert_eq!(copy.cluster_index, data.cluster_index);
        assert_eq!(copy.clusters_of(0, 1).len(), 0); // 6..3, clamped to 6..6
        assert!(copy.check_consistent().is_err());
    }
}

/// The clusters of one layer of a capture ([`Capture::layer_clusters`]).
#[derive(Debug, Clone, Copy)]
pub struct LayerClusters<'a> {
    clusters: &'a [ClusterStatistics],
    /// This layer's n_pixels + 1 CSR offsets into `clusters`.
    index: &'a [u32],
}

/// The share of its light cluster `c` keeps: all of it without the outlier bit, else
/// `keep_share` (its entry in [`Capture::keep_shares`]) where noise removal gave one,
/// else none.
pub fn kept_share(c: &ClusterStatistics, keep_share: Option<f32>) -> f32 {
    match (c.is_outlier(), keep_share) {
        (false, _) => 1.0,
        (true, Some(s)) => s,
        (true, None) => 0.0,
    }
}

impl<'a> LayerClusters<'a> {
    /// The clusters of pixel `pixel_idx`, darkest first; clamped like
    /// [`Capture::cluster_range`], so a damaged index never reads out of bounds.
    #[inline]
    pub fn of(&self, pixel_idx: usize) -> &'a [ClusterStatistics] {
        &self.clusters[self.range(pixel_idx)]
    }

    /// Where [`LayerClusters::of`] lies in [`Capture::clusters`].
    #[inline]
    pub fn range(&self, pixel_idx: usize) -> Range<usize> {
        let n = self.clusters.len();
        let start = (self.index[pixel_idx] as usize).min(n);
        let end = (self.index[pixel_idx + 1] as usize).clamp(start, n);
        start..end
    }
}
