//! `Capture::rows`: a capture of a band of rows of another, for stages that work on a
//! band of the image (a tiled filter) and read only the rows they need.

use std::ops::Range;

use crate::capture::Capture;
use crate::data::CaptureData;
use crate::error::{CaptureError, Problem};

impl Capture {
    /// The rows `rows` of this capture as a capture of their own (the header's height is
    /// the band's; the pixel indices start at the band's first row). Only those rows of
    /// every section are read, so a band of a large mapped capture touches only its pages.
    /// Sections of a newer minor version are left out: their layout is not known.
    ///
    /// The copy's invariants are checked (those of [`Capture::verify`] but for the
    /// checksums, which cover whole sections): a band of a damaged capture gets an error
    /// naming this capture's file when the damage lies in the band.
    pub fn rows(&self, rows: Range<u32>) -> Result<CaptureData, CaptureError> {
        let h = self.header();
        if rows.start >= rows.end || rows.end > h.height {
            return Err(self.error(Problem::Invariant(format!(
                "rows {}..{} are not a band of the image's {} rows",
                rows.start, rows.end, h.height
            ))));
        }
        let w = h.width as usize;
        let pixels = rows.start as usize * w..rows.end as usize * w;
        let n = h.n_pixels();
        let mut header = h.clone();
        header.height = rows.end - rows.start;
        let mut cluster_index = Vec::with_capacity(h.n_layers() * pixels.len() + 1);
        let mut clusters = Vec::new();
        cluster_index.push(0u32);
        let mut texture = Vec::with_capacity(h.n_layers() * pixels.len());
        for layer in 0..h.n_layers() {
            for p in pixels.clone() {
                clusters.extend_from_slice(self.clusters_of(layer, p));
                cluster_index.push(clusters.len() as u32);
            }
            texture.extend_from_slice(&self.texture()[layer * n..][pixels.clone()]);
        }
        let data = CaptureData {
            header,
            cluster_index,
            clusters,
            depth: self.depth()[pixels.clone()].to_vec(),
            normal: self.normal()[pixels.clone()].to_vec(),
            texture,
            emission: self.emission()[pixels.clone()].to_vec(),
            radiance: self.radiance()[pixels.clone()].to_vec(),
            sample_count: self.sample_count()[pixels].to_vec(),
            extra_sections: Vec::new(),
        };
        data.verify().map_err(|what| {
            self.error(Problem::Invariant(format!(
                "in rows {}..{}: {what}",
                rows.start, rows.end
            )))
        })?;
        Ok(data)
    }

    /// The keep shares ([`Capture::keep_shares`]) of the clusters [`Capture::rows`]
    /// copies, in its order, for the band opened from its copy. `rows` must be a band
    /// of the image (as `rows` checks).
    pub fn keep_shares_of_rows(&self, rows: Range<u32>) -> Option<Vec<f32>> {
        let shares = self.keep_shares()?;
        let h = self.header();
        let w = h.width as usize;
        let (first, end) = (rows.start as usize * w, rows.end as usize * w);
        Some(
            (0..h.n_layers())
                .flat_map(|layer| {
                    let (a, b) = (
                        self.cluster_range(layer, first).start,
                        self.cluster_range(layer, end - 1).end,
                    );
                    shares[a..b].iter().copied()
                })
                .collect(),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::example::random_capture;

    #[test]
    fn a_bands_keep_shares_follow_its_clusters() {
        let data = random_capture(5, 7, 3, 4, 9, 11);
        let mut capture = Capture::from_data(&data).unwrap();
        assert_eq!(capture.keep_shares_of_rows(2..5), None);
        let shares: Vec<f32> = (0..capture.clusters().len()).map(|i| i as f32).collect();
        capture.set_keep_shares(Some(shares.clone()));
        let band = capture.rows(2..5).unwrap();
        let band_shares = capture.keep_shares_of_rows(2..5).unwrap();
        assert_eq!(band_shares.len(), band.clusters.len());
        // Each of the band's clusters has the share of the whole's cluster it copies.
        let mut expected = Vec::new();
        for layer in 0..3 {
            for p in 10..25 {
                expected.extend(capture.cluster_range(layer, p).map(|i| shares[i]));
            }
        }
        assert_eq!(band_shares, expected);
    }

    #[test]
    fn a_band_holds_the_rows_it_names() {
        let data = random_capture(5, 7, 3, 4, 9, 11);
        let capture = Capture::from_data(&data).unwrap();
        let band = capture.rows(2..5).unwrap();
        assert_eq!((band.header.width, band.header.height), (5, 3));
        let w = 5;
        for layer in 0..capture.header().n_layers() {
            for y in 2..5 {
                for x in 0..w {
                    let (p, q) = (y * w + x, (y - 2) * w + x);
                    assert_eq!(capture.clusters_of(layer, p), band.clusters_of(layer, q));
                    assert_eq!(
                        capture.texture_of_layer(layer)[p],
                        band.texture[layer * 15 + q]
                    );
                }
            }
        }
        assert_eq!(&capture.depth()[10..25], &band.depth[..]);
        assert_eq!(&capture.sample_count()[10..25], &band.sample_count[..]);
        // The whole image is a band of itself.
        let all = capture.rows(0..7).unwrap();
        assert_eq!(all.clusters, data.clusters);
        assert_eq!(all.cluster_index, data.cluster_index);
        #[allow(clippy::reversed_empty_ranges)]
        for bad in [3..3, 4..2, 0..8] {
            let e = capture.rows(bad.clone()).unwrap_err();
            assert!(e.to_string().contains("not a band"), "{bad:?}: {e}");
        }
    }

    /// Damage outside the band is not read; damage inside it is reported.
    #[test]
    fn a_band_reports_damage_in_its_rows_only() {
        let mut data = random_capture(4, 6, 3, 4, 8, 5);
        // Pixel 0 (row 0) of the first layer gets a non-finite sum.
        let i = data.cluster_index[0] as usize;
        data.clusters[i].radiance[0] = f32::NAN;
        let bytes = data.to_bytes().unwrap();
        let capture = Capture::from_bytes(&bytes).unwrap();
        assert!(capture.verify().is_err());
        assert!(capture.rows(1..6).is_ok());
        let e = capture.rows(0..2).unwrap_err();
        assert!(e.to_string().contains("in rows 0..2"), "{e}");
    }
}
