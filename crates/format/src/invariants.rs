//! The spec's checks of a capture's sections (`formats/capture.md`, "Invariants") on
//! plain slices, so that the reader ([`Capture::open`](crate::capture::Capture::open),
//! [`Capture::verify`](crate::capture::Capture::verify)) and the writers
//! ([`CaptureData::verify`](crate::data::CaptureData::verify)) share one definition: the
//! cluster index (a CSR index) and the invariants of the clusters and G-buffers.
//!
//! Kept apart from both sides so that neither uses the other to check.

use crate::cluster::ClusterStatistics;
use crate::header::CaptureHeader;

/// The ends of a CSR index: it starts at 0 and ends at the number of clusters. O(1), so
/// that [`Capture::open`](crate::capture::Capture::open) can check it on every file.
pub(crate) fn check_index_ends(index: &[u32], n_clusters: usize) -> Result<(), String> {
    match (index.first(), index.last()) {
        (Some(0), Some(&last)) if last as usize == n_clusters => Ok(()),
        (first, last) => Err(format!(
            "runs from {first:?} to {last:?}, must run from 0 to the {n_clusters} clusters"
        )),
    }
}

/// A valid CSR index starts at 0, never decreases, gives each pixel layer at most
/// `max_clusters` clusters and ends at the number of clusters.
pub(crate) fn check_cluster_index(
    index: &[u32],
    n_clusters: usize,
    max_clusters: u32,
) -> Result<(), String> {
    check_index_ends(index, n_clusters)?;
    for (i, w) in index.windows(2).enumerate() {
        if w[1] < w[0] || w[1] - w[0] > max_clusters {
            return Err(format!(
                "pixel layer {i} has offsets {}..{}: decreasing, or more than {max_clusters} clusters",
                w[0], w[1]
            ));
        }
    }
    Ok(())
}

/// The sections the invariants are about, from a mapped capture or owned data. The
/// lengths match the header and the cluster index is valid (checked before).
pub(crate) struct Views<'a> {
    pub header: &'a CaptureHeader,
    pub cluster_index: &'a [u32],
    /// The cluster section in consecutive pieces.
    pub clusters: Vec<&'a [ClusterStatistics]>,
    pub sample_count: &'a [u32],
    pub depth: &'a [f32],
    pub normal: &'a [[f32; 3]],
    pub texture: &'a [[f32; 3]],
    pub emission: &'a [[f32; 3]],
    pub radiance: &'a [[f32; 3]],
}

/// Invariants 2–5 of the spec, and every pixel's `SPP` equal to the header's samples
/// per pixel (merge and resume add per-pixel counts under the header's total, so a
/// pixel with more samples than the header says could overflow a 31-bit count).
pub(crate) fn check_invariants(v: &Views<'_>) -> Result<(), String> {
    let header = v.header;
    let width = header.width as usize;
    let n_pixels = header.n_pixels();
    let at = |pixel: usize| format!("pixel ({}, {})", pixel % width, pixel / width);
    let spp = v.sample_count;
    // The pixel layers' clusters follow each other in index order (a valid CSR index
    // starting at 0), so one walk through the pieces meets them in turn.
    let mut walk = v.clusters.iter().flat_map(|p| p.iter());
    for layer in 0..header.n_layers() {
        for (pixel, &n_pixel) in spp.iter().enumerate() {
            let i = layer * n_pixels + pixel;
            let n = (v.cluster_index[i + 1] - v.cluster_index[i]) as usize;
            let mut total: u64 = 0;
            let mut previous_max = None;
            for (k, c) in walk.by_ref().take(n).enumerate() {
                let finite = c
                    .radiance
                    .iter()
                    .chain(&c.irradiance)
                    .all(|v| v.is_finite())
                    && c.min.is_finite()
                    && c.max.is_finite();
                if c.n_samples() == 0 || !finite || !(0.0 <= c.min && c.min <= c.max) {
                    return Err(format!(
                        "{} layer {layer} cluster {k}: {} samples, luminance {}..{}, finite sums: {finite}",
                        at(pixel),
                        c.n_samples(),
                        c.min,
                        c.max
                    ));
                }
                if let Some(max) = previous_max
                    && max > c.min
                {
                    return Err(format!(
                        "{} layer {layer}: clusters {} and {k} are not sorted by luminance ({max} > {})",
                        at(pixel),
                        k - 1,
                        c.min
                    ));
                }
                previous_max = Some(c.max);
                total += c.n_samples() as u64;
            }
            if total != n_pixel as u64 {
                return Err(format!(
                    "{} layer {layer}: cluster counts sum to {total}, the pixel has {n_pixel} samples",
                    at(pixel)
                ));
            }
        }
    }
    // After the clusters, so that a pixel whose SPP disagrees with its own clusters is
    // reported as that (the more specific message).
    if let Some(p) = spp.iter().position(|&n| n != header.samples_per_pixel) {
        return Err(format!(
            "{} has {} samples in SPP, the header says {} samples per pixel",
            at(p),
            spp[p],
            header.samples_per_pixel
        ));
    }
    let finite3 = |v: &[f32; 3]| v.iter().all(|x| x.is_finite());
    let buffers: [(&str, Option<usize>); 5] = [
        (
            "DEPTH",
            v.depth.iter().position(|d| !d.is_finite() || *d < 0.0),
        ),
        ("NORMAL", v.normal.iter().position(|v| !finite3(v))),
        ("TEXTURE", v.texture.iter().position(|v| !finite3(v))),
        ("EMISSION", v.emission.iter().position(|v| !finite3(v))),
        ("RADIANCE", v.radiance.iter().position(|v| !finite3(v))),
    ];
    for (name, bad) in buffers {
        if let Some(i) = bad {
            return Err(format!(
                "{name} element {i} is not finite (or a negative depth)"
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn index_checks() {
        assert!(check_cluster_index(&[0, 2, 2, 5], 5, 8).is_ok());
        assert!(check_cluster_index(&[1, 2], 2, 8).is_err());
        assert!(check_cluster_index(&[0, 2], 3, 8).is_err());
        assert!(check_cluster_index(&[0, 3, 2, 5], 5, 8).is_err());
        assert!(check_cluster_index(&[0, 9], 9, 8).is_err());
        assert!(check_cluster_index(&[], 0, 8).is_err());
    }
}
