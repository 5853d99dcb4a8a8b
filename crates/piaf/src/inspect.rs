//! `inspect` and `compare` as data: what a capture holds, and what differs between two,
//! as structures the command line prints as text or JSON (and Python returns).

use std::path::Path;

use piaf_format::{Capture, CaptureHeader, CaptureStatistics};
use serde::Serialize;
use serde_json::Value;

use crate::error::{Context, Error, Result};
use crate::open::{ReadMode, decode_archive, read_archive, starts_as_archive};

/// The format version and size of a capture file.
#[derive(Debug, Clone, Serialize)]
pub struct FormatVersion {
    pub file_len: u64,
    pub flags: u32,
    pub major: u16,
    pub minor: u16,
}

/// One entry of the section table.
#[derive(Debug, Clone, Serialize)]
pub struct SectionSummary {
    pub crc32: u32,
    pub element_count: u64,
    pub element_size: u32,
    pub element_type: u32,
    /// Whether this version of piaf knows the tag (unknown sections are skipped).
    pub known: bool,
    pub length: u64,
    pub offset: u64,
    pub tag: String,
}

/// What an archive's prelude says (`formats/archive.md`), when the file inspected is an
/// archive rather than a capture.
#[derive(Debug, Clone, Serialize)]
pub struct ArchiveInfo {
    pub archive_len: u64,
    pub capture_len: u64,
    pub major: u16,
    /// The largest relative error of a rounded value (0 when exact).
    pub max_relative_error: f32,
    pub minor: u16,
    /// `exact` or `f16`.
    pub precision: String,
    /// Whether `SUMS` (which resuming and merging need) was left out.
    pub sums_left_out: bool,
    /// Cluster values rounded (0 when exact).
    pub values_rounded: u64,
}

impl ArchiveInfo {
    pub fn of(s: &piaf_archive::ArchiveSummary) -> Self {
        Self {
            archive_len: s.archive_len,
            capture_len: s.capture_len,
            major: s.major,
            max_relative_error: s.loss.max_relative_error,
            minor: s.minor,
            precision: s.precision.name().to_string(),
            sums_left_out: s.sections_left_out,
            values_rounded: s.loss.values_rounded,
        }
    }
}

/// What `piaf inspect` shows. Fields are in alphabetical order, as the JSON has them.
#[derive(Debug, Clone, Serialize)]
pub struct Inspection {
    /// The archive's own description when the file is an archive (the rest describes
    /// the capture it decodes to); `None` for a capture.
    pub archive: Option<ArchiveInfo>,
    /// Where the binned mixing's bins lie, per layer: log2 of the luminance of the centre
    /// of its bottom lit bin (`piaf_filter::BinScales::log2_bottoms`), from the whole
    /// capture's light. `piaf filter --rows ... --bin-scales` takes them, so that a band
    /// reads only its rows.
    pub bin_scales: Vec<f32>,
    pub format: FormatVersion,
    pub header: CaptureHeader,
    /// The capture's path, as text (lossy where it is not UTF-8).
    pub path: String,
    pub sections: Vec<SectionSummary>,
    pub statistics: CaptureStatistics,
    /// Whether every checksum and invariant was checked (and held).
    pub verified: bool,
}

/// Opens the capture at `path` read-only, as `read.open` does, and, when the file is an
/// archive, what its prelude says. An archive is read once: its prelude described, its
/// capture decoded.
pub fn open_described(path: &Path, read: ReadMode) -> Result<(Capture, Option<ArchiveInfo>)> {
    let (capture, archive) = if starts_as_archive(path) {
        let bytes = read_archive(path)?;
        let summary = piaf_archive::summarize(&bytes, path)?;
        (
            decode_archive(&bytes, path),
            Some(ArchiveInfo::of(&summary)),
        )
    } else {
        (read.open(path, false), None)
    };
    Ok((capture.context("opening the capture")?, archive))
}

/// Opens the capture at `path` (verifying it first when `verify`) and describes it.
pub fn inspect(path: &Path, verify: bool, read: ReadMode) -> Result<Inspection> {
    let (capture, archive) = open_described(path, read)?;
    if verify {
        capture.verify().context("verifying the capture")?;
    }
    Ok(Inspection {
        archive,
        ..describe(&capture, verify)?
    })
}

/// What `piaf inspect` shows of an already open capture; `verified` says whether the
/// caller verified it (this reads the cluster index and clusters for the statistics,
/// and checks only that its cluster index can be read).
pub fn describe(capture: &Capture, verified: bool) -> Result<Inspection> {
    let statistics = CaptureStatistics::try_of(capture).context("reading the cluster index")?;
    let p = capture.prelude();
    Ok(Inspection {
        archive: None,
        // After the cluster index is known to hold.
        bin_scales: piaf_filter::BinScales::of(capture).log2_bottoms(),
        format: FormatVersion {
            file_len: p.file_len,
            flags: p.flags,
            major: p.major,
            minor: p.minor,
        },
        header: capture.header().clone(),
        path: capture.path().to_string_lossy().into_owned(),
        sections: section_table(capture),
        statistics,
        verified,
    })
}

/// The section table of an open capture, as `piaf inspect` lists it.
pub fn section_table(capture: &Capture) -> Vec<SectionSummary> {
    capture
        .sections()
        .iter()
        .map(|e| SectionSummary {
            crc32: e.crc32,
            element_count: e.element_count,
            element_size: e.element_size,
            element_type: e.element_type,
            known: e.kind().is_some(),
            length: e.length,
            offset: e.offset,
            tag: e.tag_name(),
        })
        .collect()
}

/// One header field that differs.
#[derive(Debug, Clone, Serialize)]
pub struct HeaderDifference {
    pub field: String,
    pub a: Value,
    pub b: Value,
}

/// One layer of both captures.
#[derive(Debug, Clone, Serialize)]
pub struct LayerDifference {
    pub layer: usize,
    pub name: String,
    pub clusters_a: u64,
    pub clusters_b: u64,
    /// Mean layer radiance (luminance) of A and B: the layer's share of the image.
    pub energy_a: f64,
    pub energy_b: f64,
    /// (B − A) / A, or 0 when both are 0.
    pub energy_relative_difference: f64,
}

/// The per-pixel difference of the path-traced images.
#[derive(Debug, Clone, Serialize)]
pub struct RadianceDifference {
    /// Mean over pixels of the per-pixel difference, mean over channels of |A − B|.
    pub mean_abs: f64,
    /// Largest per-pixel difference and where it is.
    pub max_abs: f64,
    pub max_at: [u32; 2],
}

/// What `piaf compare` shows.
#[derive(Debug, Clone, Serialize)]
pub struct Comparison {
    pub a: String,
    pub b: String,
    pub header: Vec<HeaderDifference>,
    pub layers: Vec<LayerDifference>,
    pub radiance: RadianceDifference,
}

/// Compares the captures at `a_path` and `b_path`, of the same image size.
pub fn compare(a_path: &Path, b_path: &Path, read: ReadMode) -> Result<Comparison> {
    let a = read
        .open(a_path, false)
        .context("opening the first capture")?;
    let b = read
        .open(b_path, false)
        .context("opening the second capture")?;
    let (ha, hb) = (a.header(), b.header());
    if (ha.width, ha.height) != (hb.width, hb.height) {
        return Err(Error::input(format!(
            "cannot compare captures of different resolutions: {} is {} × {}, {} is {} × {}",
            a.path().display(),
            ha.width,
            ha.height,
            b.path().display(),
            hb.width,
            hb.height
        )));
    }
    let to_value = |h: &CaptureHeader| serde_json::to_value(h).expect("a header serialises");
    let mut header = Vec::new();
    diff_values("", &to_value(ha), &to_value(hb), &mut header);

    let sa = CaptureStatistics::try_of(&a).context("reading the first capture's cluster index")?;
    let sb = CaptureStatistics::try_of(&b).context("reading the second capture's cluster index")?;
    let lum = |c: [f64; 3]| 0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2];
    let layers = sa
        .layers
        .iter()
        .zip(&sb.layers)
        .enumerate()
        .map(|(layer, (la, lb))| {
            let (ea, eb) = (lum(la.mean_radiance), lum(lb.mean_radiance));
            LayerDifference {
                layer,
                name: la.name.clone(),
                clusters_a: la.n_clusters,
                clusters_b: lb.n_clusters,
                energy_a: ea,
                energy_b: eb,
                energy_relative_difference: if ea == 0.0 && eb == 0.0 {
                    0.0
                } else {
                    (eb - ea) / ea.abs().max(f64::MIN_POSITIVE)
                },
            }
        })
        .collect();

    let mut radiance = RadianceDifference {
        mean_abs: 0.0,
        max_abs: 0.0,
        max_at: [0, 0],
    };
    let n_pixels = a.radiance().len();
    for (i, (pa, pb)) in a.radiance().iter().zip(b.radiance()).enumerate() {
        let d = (0..3).map(|c| (pa[c] - pb[c]).abs() as f64).sum::<f64>() / 3.0;
        radiance.mean_abs += d / n_pixels as f64;
        if d > radiance.max_abs {
            radiance.max_abs = d;
            radiance.max_at = [i as u32 % ha.width, i as u32 / ha.width];
        }
    }
    Ok(Comparison {
        a: a.path().display().to_string(),
        b: b.path().display().to_string(),
        header,
        layers,
        radiance,
    })
}

/// Lists the leaves where `a` and `b` differ, with dotted paths (`camera.eye`).
fn diff_values(path: &str, a: &Value, b: &Value, out: &mut Vec<HeaderDifference>) {
    let join = |k: &str| {
        if path.is_empty() {
            k.to_string()
        } else {
            format!("{path}.{k}")
        }
    };
    match (a, b) {
        (Value::Object(ma), Value::Object(mb)) => {
            let mut keys: Vec<&String> = ma.keys().chain(mb.keys()).collect();
            keys.sort();
            keys.dedup();
            for k in keys {
                let null = Value::Null;
                diff_values(
                    &join(k),
                    ma.get(k).unwrap_or(&null),
                    mb.get(k).unwrap_or(&null),
                    out,
                );
            }
        }
        _ if a != b => out.push(HeaderDifference {
            field: path.to_string(),
            a: a.clone(),
            b: b.clone(),
        }),
        _ => {}
    }
}
