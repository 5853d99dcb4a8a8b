//! Merging captures of one scene rendered with different seeds, so that a render can be
//! split across processes or machines and joined.
//!
//! The exact per-pixel sums (`SUMS`) add. The clusters of a pixel layer merge the way
//! samples join clusters (§4.1): each cluster of the next capture joins the clusters it
//! overlaps or lies within µ of (they become one), or is inserted in luminance order;
//! then adjacent pairs merge by the score of Eqn. 6 down to `max_clusters`, as after a
//! batch of samples.

use piaf_format::{Capture, CaptureData, ClusterStatistics, CountOverflow, SUMS_TAG, StageTiming};

use crate::cluster_rows::ClusterRows;
use crate::clusters::merge_to;
use crate::render::RenderedCapture;
use crate::resume::{ResumeError, settings_from_header};
use crate::sums::{ImageSums, decode_sums};

/// Why captures cannot be merged.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MergeError {
    #[error("merging needs at least two captures")]
    TooFew,
    #[error("capture {index} (counting from 1) cannot be merged: {source}")]
    Capture {
        index: usize,
        #[source]
        source: ResumeError,
    },
    #[error(
        "capture {index} (counting from 1) is not a render of the same scene and settings as the first: {what}"
    )]
    Mismatch { index: usize, what: String },
    #[error("seed {0} appears in more than one capture: their samples are the same samples")]
    SameSeed(u64),
    #[error("the merged capture would have {0} samples per pixel, more than 2^31 − 1")]
    TooManySamples(u64),
    #[error(
        "pixel ({x}, {y}) layer {layer}: the joined clusters would hold more than 2^31 − 1 samples (the captures' sample counts disagree with their headers)"
    )]
    CountOverflow { x: u32, y: u32, layer: usize },
    #[error("the merged capture would fail --verify: {0}")]
    Inconsistent(String),
}

/// The seeds a capture holds: its own, or those it was merged from.
fn seeds_of(capture: &Capture) -> Vec<u64> {
    let h = capture.header();
    match h.metadata.get("merged seeds") {
        Some(list) => list
            .split(',')
            .filter_map(|s| s.trim().parse().ok())
            .collect(),
        None => vec![h.seed],
    }
}

/// What must agree for two captures to be renders of one image.
fn identity(capture: &Capture) -> Result<Vec<(&'static str, String)>, ResumeError> {
    if capture.extra_section(SUMS_TAG).is_none() {
        return Err(ResumeError::NoSums);
    }
    let h = capture.header();
    let mut settings = settings_from_header(h)?;
    settings.spp = 0;
    settings.seed = 0;
    Ok(vec![
        (
            "scene",
            format!("{} {}", h.scene.name, h.scene.content_hash),
        ),
        ("camera", format!("{:?}", h.camera)),
        ("image size", format!("{} × {}", h.width, h.height)),
        ("layers", format!("{:?}", h.layers)),
        ("settings", format!("{:?}", settings)),
    ])
}

/// Merges `captures` into one capture of all their samples. They should have been
/// verified; what merging relies on (the cluster index, every pixel's samples in `SPP`
/// and `SUMS` equal to the header's) is checked again here, and the result is verified
/// before it is returned, so damage is a typed error, never a panic or a bad capture.
pub fn merge_captures(captures: &[&Capture]) -> Result<CaptureData, MergeError> {
    if captures.len() < 2 {
        return Err(MergeError::TooFew);
    }
    let first = captures[0];
    let reference = identity(first).map_err(|source| MergeError::Capture { index: 1, source })?;
    let mut seeds = Vec::new();
    for (i, c) in captures.iter().enumerate() {
        let index = i + 1;
        let id = identity(c).map_err(|source| MergeError::Capture { index, source })?;
        if let Some(((what, a), (_, b))) = reference.iter().zip(&id).find(|(a, b)| a != b) {
            return Err(MergeError::Mismatch {
                index,
                what: format!("{what}: {a} against {b}"),
            });
        }
        for seed in seeds_of(c) {
            if seeds.contains(&seed) {
                return Err(MergeError::SameSeed(seed));
            }
            seeds.push(seed);
        }
    }
    let total: u64 = captures
        .iter()
        .map(|c| c.header().samples_per_pixel as u64)
        .sum();
    if total > ClusterStatistics::MAX_SAMPLES as u64 {
        return Err(MergeError::TooManySamples(total));
    }

    let h = first.header();
    let (n_pixels, n_layers) = (h.n_pixels(), h.n_layers());
    let params = settings_from_header(h)
        .map_err(|source| MergeError::Capture { index: 1, source })?
        .clusters
        .expect("captures are traced with clusters");
    let max_clusters = params.max_clusters;
    let mut sums = ImageSums::new(n_pixels, n_layers);
    for (i, c) in captures.iter().enumerate() {
        let bytes = c.extra_section(SUMS_TAG).ok_or(MergeError::Capture {
            index: i + 1,
            source: ResumeError::NoSums,
        })?;
        let as_error = |source| MergeError::Capture {
            index: i + 1,
            source,
        };
        // The sums' samples are checked against SPP and the header: the total above
        // counts headers, the clusters below count SPP.
        let more = decode_sums(bytes, c.header(), c.sample_count())
            .map_err(|e| as_error(ResumeError::BadSums(e)))?;
        c.check_cluster_index()
            .map_err(|e| as_error(ResumeError::Damaged(e.problem.to_string())))?;
        sums.add(&more);
    }

    // One pixel layer at a time in a scratch buffer with room for every capture's
    // clusters; the rows keep only the `max_clusters` left after merging down. (Room of
    // the scratch size for every pixel layer grew with the number of captures: a hundred
    // captures of 255 clusters asked for 25 500 slots per pixel layer.)
    let cap = max_clusters * captures.len();
    let mut items = vec![ClusterStatistics::default(); cap];
    let views: Vec<Vec<_>> = (0..n_layers)
        .map(|layer| captures.iter().map(|c| c.layer_clusters(layer)).collect())
        .collect();
    let (w, rows) = (h.width as usize, h.height as usize);
    let clusters = ClusterRows::from_fn(w, rows, n_layers, |layer, p, out| {
        let overflow = || MergeError::CountOverflow {
            x: (p % w) as u32,
            y: (p / w) as u32,
            layer,
        };
        let items = &mut items[..];
        let mut len = 0;
        for view in &views[layer] {
            for c in view.of(p) {
                let mut c = *c;
                c.set_outlier(false);
                absorb(items, &mut len, c, params.mu).map_err(|_| overflow())?;
            }
        }
        // Eqn. 6 merges pairs until `max_clusters` are left, which overflows a count
        // if the pixel layer holds more samples than 31 bits (cluster counts that
        // disagree with SPP, in a capture that was not verified).
        let n: u64 = items[..len].iter().map(|c| c.n_samples() as u64).sum();
        if n > ClusterStatistics::MAX_SAMPLES as u64 {
            return Err(overflow());
        }
        merge_to(items, &mut len, max_clusters, params.phi, params.gradient);
        out.extend_from_slice(&items[..len]);
        Ok(())
    })?;

    let mut header = h.clone();
    header.samples_per_pixel = total as u32;
    header.timings = vec![StageTiming {
        stage: "trace".into(),
        seconds: captures
            .iter()
            .flat_map(|c| &c.header().timings)
            .filter(|t| t.stage == "trace")
            .map(|t| t.seconds)
            .sum(),
    }];
    let seed_list: Vec<String> = seeds.iter().map(u64::to_string).collect();
    header
        .metadata
        .insert("merged seeds".into(), seed_list.join(", "));
    let rays = sums.total_rays();
    header.metadata.insert("rays".into(), rays.to_string());
    let merged = RenderedCapture::new(header, sums, clusters).to_data();
    // f32 cluster sums can overflow when clusters join; such a capture is refused here
    // rather than by the writer, with the reason.
    merged.verify().map_err(MergeError::Inconsistent)?;
    Ok(merged)
}

/// Adds cluster `c` to the sorted, disjoint clusters `items[..*len]` as a sample joins
/// them (`clusters::add_sample`): every cluster whose interval meets c's, or lies within
/// µ·L of it (L the luminance at the gap's upper end), becomes one with c; if there is
/// none, c is inserted in order. `items` must have room for one more. The joined count
/// overflowing 31 bits is an error (captures whose counts disagree with their headers),
/// and leaves `items` unchanged.
fn absorb(
    items: &mut [ClusterStatistics],
    len: &mut usize,
    c: ClusterStatistics,
    mu: f32,
) -> Result<(), CountOverflow> {
    let n = *len;
    let near = |x: &ClusterStatistics| {
        let gap = (x.min - c.max).max(c.min - x.max);
        gap <= 0.0 || gap <= mu * x.min.max(c.min)
    };
    // The clusters that join are consecutive: the intervals are sorted and disjoint.
    let first = items[..n].iter().position(near);
    let Some(first) = first else {
        let at = items[..n].partition_point(|x| x.max < c.min);
        items.copy_within(at..n, at + 1);
        items[at] = c;
        *len = n + 1;
        return Ok(());
    };
    let last = first + items[first..n].iter().take_while(|x| near(x)).count() - 1;
    let mut joined = c;
    for x in &items[first..=last] {
        joined.merge(x)?;
    }
    items[first] = joined;
    items.copy_within(last + 1..n, first + 1);
    *len = n - (last - first);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cluster(lo: f32, hi: f32, n: u32) -> ClusterStatistics {
        let mut c = ClusterStatistics::from_sample([lo; 3], [lo; 3]);
        c.min = lo;
        c.max = hi;
        for _ in 1..n {
            c.add_sample([hi; 3], [hi; 3], hi).unwrap();
        }
        c
    }

    #[test]
    fn absorb_joins_overlapping_and_near_clusters_and_inserts_far_ones_in_order() {
        let mut items = vec![ClusterStatistics::default(); 8];
        let mut len = 0;
        absorb(&mut items, &mut len, cluster(1.0, 2.0, 3), 0.5).unwrap();
        absorb(&mut items, &mut len, cluster(10.0, 12.0, 2), 0.5).unwrap();
        absorb(&mut items, &mut len, cluster(0.0, 0.0, 4), 0.5).unwrap();
        assert_eq!(len, 3);
        assert_eq!(
            items[..len].iter().map(|c| c.min).collect::<Vec<_>>(),
            [0.0, 1.0, 10.0]
        );
        // Bridges the first two: [1.5, 8] meets [1, 2] and lies within 0.5 · 10 of [10, 12].
        absorb(&mut items, &mut len, cluster(1.5, 8.0, 5), 0.5).unwrap();
        assert_eq!(len, 2);
        assert_eq!(
            (items[1].min, items[1].max, items[1].n_samples()),
            (1.0, 12.0, 10)
        );
        let total: u32 = items[..len].iter().map(|c| c.n_samples()).sum();
        assert_eq!(total, 14);
    }
}
