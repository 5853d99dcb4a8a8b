//! The tiled filter: a band of rows of the filtered image from only the rows of the
//! capture its windows reach (`filter_band`), and the bands put back together
//! (`stitch`) into the image the whole filter gives, bit for bit.
//!
//! **What a band reads.** Row y of the Poisson filter's image needs the clusters of rows
//! y − h .. y + h (h = σ / 2) and their outlier bits; the outlier bit of a cluster in row
//! y′ needs noise removal's window, rows y′ − h .. y′ + h. A band y0..y1 therefore reads
//! rows y0 − 2h .. y1 + 2h with noise removal, y0 − h .. y1 + h without (its *halo*), and
//! filters that copy as a capture of its own: each pixel's value is computed exactly as
//! in the whole image, from the same inputs in the same order. With the binned mixing
//! (the default) the copy's filter is also given where that mixing's bins lie
//! (`piaf_filter::BinScales`, from the whole capture's light): worked out once by a
//! farm's driver and given to every band (`filter_band_with_bin_scales`), or else read
//! by the band from every cluster of the capture.
//!
//! **What it cannot do alone.** Keeping the energy noise removal drops spreads it over
//! the whole image (with widths that grow until the image's size, `piaf_filter`'s
//! energy module). A band keeps its pixels' rejected energy e(p) per layer instead, and
//! `stitch` spreads the stitched e over the stitched image once, as the whole filter
//! does. OIDN
//! sees the whole image at once and has no bands.

use std::ops::Range;
use std::path::{Path, PathBuf};
use std::time::Instant;

use piaf_filter::{EnergyParams, FilterParams};
use piaf_format::Capture;

use crate::error::{Context, Error, Result};
use crate::filter::{
    FilterMethod, FilterRequest, Preview, filter_after_noise_removal, remove_noise,
};
use crate::open::ReadMode;
use crate::outputs::{FileKind, OutputSet};
use crate::render::check_exposure;

/// Rows `first_row .. first_row + rows` of a filtered image of `width` × `height`.
#[derive(Debug, Clone, PartialEq)]
pub struct Band {
    pub width: u32,
    pub height: u32,
    pub first_row: u32,
    /// The band's pixels, before the rejected energy is spread (`stitch` spreads it).
    pub image: Vec<[f32; 3]>,
    /// Each pixel's rejected energy, one image of the band per layer of the capture,
    /// when the filter keeps it; `None` when nothing is to be spread (no noise removal,
    /// or `energy_keep` off).
    pub rejected: Option<Vec<Vec<[f32; 3]>>>,
    /// What this is a band of, in ASCII: the capture (its header and section-table
    /// checksums) and the filter's settings. `stitch` refuses bands of different sources.
    pub source: String,
    pub filter_seconds: f64,
}

impl Band {
    pub fn rows(&self) -> Range<u32> {
        self.first_row..self.first_row + self.image.len() as u32 / self.width.max(1)
    }
}

/// The rows above and below a band that its filter reads: σ / 2 for the filter's
/// window and r more for the patches of its window's pixels, and σ / 2 again for noise
/// removal's window when it runs.
pub fn band_halo(request: &FilterRequest) -> Result<u32> {
    // The density does not change the halo, only whether noise removal runs.
    let (params, rejection) = request.check(1)?;
    Ok(halo(request.sigma, &params, rejection.is_some()))
}

fn halo(sigma: u32, params: &FilterParams, with_noise_removal: bool) -> u32 {
    let half = sigma / 2;
    filter_reach(sigma, params) + if with_noise_removal { half } else { 0 }
}

/// The rows above and below a pixel that the filter reads.
fn filter_reach(sigma: u32, params: &FilterParams) -> u32 {
    sigma / 2 + params.patch_radius_used()
}

/// The rows `rows` of `request`'s image of `capture`, reading only those rows and their
/// halo ([`band_halo`]), and, with the binned mixing, every cluster of the capture for
/// where its bins lie ([`filter_band_with_bin_scales`] is given them instead). The
/// capture is only read. Checks the invariants of the rows it reads (the checksums
/// cover whole sections, which a band does not read).
pub fn filter_band(capture: &Capture, request: &FilterRequest, rows: Range<u32>) -> Result<Band> {
    filter_band_with_bin_scales(capture, request, rows, None)
}

/// [`filter_band`], the binned mixing's bins placed by `bin_scales` where given
/// (`piaf_filter::BinScales::of` the whole capture, worked out once for every band, so
/// that a band reads only its rows and halo); `None` works them out from `capture`.
/// Bands given other scales than the whole capture's are not of the whole filter's
/// image: their source names the scales, so `stitch` refuses to mix them.
pub fn filter_band_with_bin_scales(
    capture: &Capture,
    request: &FilterRequest,
    rows: Range<u32>,
    bin_scales: Option<&piaf_filter::BinScales>,
) -> Result<Band> {
    let (params, rejection) = request.check(capture.header().samples_per_pixel)?;
    let halo = halo(request.sigma, &params, rejection.is_some());
    if request.method == FilterMethod::Oidn {
        return Err(Error::parameter(
            "OIDN filters the whole image at once (its network sees every pixel) and has no bands: filter without --rows",
        ));
    }
    let h = capture.header();
    let (width, height) = (h.width, h.height);
    check_rows(&rows, height)?;
    let start = Instant::now();
    let around = |margin: u32| rows.start.saturating_sub(margin)..(rows.end + margin).min(height);
    // The copied rows are encoded, then dropped before the bytes are opened: two copies
    // of the band at most, not three.
    let band_of = |capture: &Capture, rows: Range<u32>| -> Result<Capture> {
        let what = "reading the band's rows of the capture";
        let bytes = capture
            .rows(rows.clone())
            .context(what)?
            .to_bytes()
            .context(what)?;
        let mut band = Capture::from_bytes(&bytes).context(what)?;
        band.set_keep_shares(capture.keep_shares_of_rows(rows));
        Ok(band)
    };
    // Noise removal on the rows the filter's windows reach, from their own halo; then
    // the filter on those rows alone (their outlier bits and keep shares copied with
    // them).
    let read = around(halo);
    let mut copy = band_of(capture, read.clone())?;
    let rejection = remove_noise(&mut copy, rejection)?;
    let filtered_rows = around(filter_reach(request.sigma, &params));
    let first = filtered_rows.start - read.start;
    let copy = band_of(&copy, first..first + filtered_rows.len() as u32)?;
    let keep_energy = rejection.is_some() && request.energy_keep;
    let without_energy = FilterRequest {
        energy_keep: false,
        ..*request
    };
    // The binned mixing places its bins by the light of the whole capture: given, or a
    // pass over all its clusters, which a band reads for that alone.
    let bin_scales = request.uses_bin_scales().then(|| {
        bin_scales
            .cloned()
            .unwrap_or_else(|| piaf_filter::BinScales::of(capture))
    });
    let whole = filter_after_noise_removal(
        &copy,
        &without_energy,
        &params,
        rejection,
        bin_scales.as_ref(),
        None,
    )?;
    let bins = bin_scales.map_or(String::new(), |s| format!(" bins={:?}", s.log2_bottoms()));
    let w = width as usize;
    let band = (rows.start - filtered_rows.start) as usize * w
        ..(rows.end - filtered_rows.start) as usize * w;
    let rejected = keep_energy.then(|| {
        piaf_filter::rejected_radiance_by_layer(&copy)
            .into_iter()
            .map(|layer| layer[band.clone()].to_vec())
            .collect()
    });
    let rejection = whole
        .rejection
        .map_or("none".to_string(), |r| format!("d={}", r.density_text()));
    Ok(Band {
        width,
        height,
        first_row: rows.start,
        image: whole.image[band].to_vec(),
        rejected,
        source: format!(
            "{}; {} sigma={} mu={} mixing={:?}{bins} patch radius={}; noise removal {rejection}; energy {}",
            capture_id(capture),
            request.method.name(),
            request.sigma,
            request.mu,
            request.mixing,
            request.patch_radius,
            if keep_energy { "kept" } else { "dropped" },
        ),
        filter_seconds: start.elapsed().as_secs_f64(),
    })
}

/// What names `capture` in a band's source: its header and section-table checksums
/// (through the table, every section's).
fn capture_id(capture: &Capture) -> String {
    let p = capture.prelude();
    format!("capture {:08x}{:08x}", p.header_crc32, p.table_crc32)
}

fn check_rows(rows: &Range<u32>, height: u32) -> Result<()> {
    if rows.start >= rows.end || rows.end > height {
        return Err(Error::parameter(format!(
            "rows {}..{} are not a band of the image's {height} rows (give Y0..Y1 with 0 ≤ Y0 < Y1 ≤ {height})",
            rows.start, rows.end
        )));
    }
    Ok(())
}

/// The bin scales `bottoms` (as `piaf_filter::BinScales::log2_bottoms` gives them, one
/// per layer) given by `what` (a flag or argument); a parameter error if one is not a
/// finite number.
pub fn bin_scales_from(bottoms: &[f32], what: &str) -> Result<piaf_filter::BinScales> {
    piaf_filter::BinScales::from_log2_bottoms(bottoms).ok_or_else(|| {
        Error::parameter(format!(
            "{what} {bottoms:?}: every bin scale must be a finite number"
        ))
    })
}

/// Parses `Y0..Y1` (the spelling of `--rows`).
pub fn parse_rows(text: &str) -> Result<Range<u32>> {
    let bad = || Error::parameter(format!("--rows {text:?}: expected Y0..Y1, e.g. 0..64"));
    let (a, b) = text.split_once("..").ok_or_else(bad)?;
    let (a, b) = (
        a.trim().parse().map_err(|_| bad())?,
        b.trim().parse().map_err(|_| bad())?,
    );
    Ok(a..b)
}

/// The image `bands` make together: every row of `capture`'s image once, from bands of
/// one source, with their rejected energy spread over it as the whole filter spreads it
/// (only the capture's header, first-hit depth and texture terms are read).
pub fn stitch(capture: &Capture, bands: &[Band]) -> Result<Vec<[f32; 3]>> {
    let h = capture.header();
    let (width, height) = (h.width, h.height);
    let Some(first) = bands.first() else {
        return Err(Error::parameter("no bands to stitch"));
    };
    let mut order: Vec<&Band> = bands.iter().collect();
    order.sort_by_key(|b| b.first_row);
    let mut next = 0;
    for b in &order {
        if (b.width, b.height) != (width, height) {
            return Err(Error::input(format!(
                "a band of rows {:?} is of a {} × {} image, the capture's is {width} × {height}",
                b.rows(),
                b.width,
                b.height
            )));
        }
        if b.source != first.source {
            return Err(Error::input(format!(
                "the bands are of different filters or captures: {:?} and {:?}",
                first.source, b.source
            )));
        }
        if b.image.len() % width as usize != 0
            || b.rejected.as_ref().is_some_and(|r| {
                r.len() != h.n_layers() || r.iter().any(|l| l.len() != b.image.len())
            })
        {
            return Err(Error::input(format!(
                "the band from row {} does not hold whole rows of {width} pixels (with its rejected energy as many again for each of the capture's {} layers)",
                b.first_row,
                h.n_layers()
            )));
        }
        let rows = b.rows();
        if rows.start > next || rows.is_empty() {
            return Err(Error::input(format!(
                "the bands do not cover rows 0..{height}: rows {next}..{} are missing",
                rows.start
            )));
        }
        if rows.start < next {
            return Err(Error::input(format!(
                "the bands do not cover rows 0..{height} once each: rows {}..{next} are in two bands",
                rows.start
            )));
        }
        next = rows.end;
    }
    if next != height {
        return Err(Error::input(format!(
            "the bands do not cover rows 0..{height}: rows {next}..{height} are missing"
        )));
    }
    let mut image: Vec<[f32; 3]> = order.iter().flat_map(|b| b.image.iter().copied()).collect();
    if first.rejected.is_some() {
        let rejected: Vec<Vec<[f32; 3]>> = (0..h.n_layers())
            .map(|layer| {
                order
                    .iter()
                    .flat_map(|b| b.rejected.iter().flat_map(|r| r[layer].iter().copied()))
                    .collect()
            })
            .collect();
        piaf_filter::spread_rejected(capture, &mut image, &rejected, &EnergyParams::default())?;
    }
    Ok(image)
}

/// `piaf filter --rows`: the band `rows` of `request`'s image of the capture at `path`,
/// written to the EXR `out` as a band of the whole image ([`piaf_metrics::ExrBand`]).
/// The capture is mapped read-only and only the band's rows and halo are read, and,
/// with the binned mixing and no `bin_scales`, every cluster for where its bins lie
/// ([`filter_band_with_bin_scales`]).
pub fn filter_band_file(
    path: &Path,
    request: &FilterRequest,
    rows: Range<u32>,
    bin_scales: Option<&piaf_filter::BinScales>,
    out: &Path,
    read: ReadMode,
) -> Result<Band> {
    band_halo(request)?;
    let mut outputs = OutputSet::new(&[path]);
    outputs.plan("--out", out, FileKind::Exr)?;
    let capture = read.open(path, false).context("opening the capture")?;
    let band = filter_band_with_bin_scales(&capture, request, rows, bin_scales)?;
    let exr = piaf_metrics::ExrBand {
        full: (band.width, band.height),
        first_row: band.first_row,
        rows: band.rows().len() as u32,
        rgb: band.image.clone(),
        rejected: band.rejected.clone(),
        source: band.source.clone(),
    };
    outputs.stage_bytes(out, &piaf_metrics::encode_exr_band(out, &exr)?)?;
    outputs.commit()?;
    Ok(band)
}

/// `piaf stitch`: the bands in the EXRs `bands` (of `piaf filter --rows`) of the capture
/// at `path` stitched into the EXR `out` (and a preview): the image `piaf filter` gives.
pub fn stitch_files(
    path: &Path,
    bands: &[PathBuf],
    out: &Path,
    preview: Option<&Preview>,
    read: ReadMode,
) -> Result<Vec<[f32; 3]>> {
    if let Some(p) = preview {
        check_exposure(p.exposure)?;
    }
    let mut inputs: Vec<&Path> = vec![path];
    inputs.extend(bands.iter().map(PathBuf::as_path));
    let mut outputs = OutputSet::new(&inputs);
    outputs.plan("--out", out, FileKind::Exr)?;
    if let Some(p) = preview {
        outputs.plan("--png", &p.path, FileKind::Png)?;
    }
    let capture = read.open(path, false).context("opening the capture")?;
    let source_prefix = format!("{};", capture_id(&capture));
    let mut read_bands = Vec::with_capacity(bands.len());
    for file in bands {
        let b = piaf_metrics::read_exr_band(file)?;
        if !b.source.starts_with(&source_prefix) {
            return Err(Error::input(format!(
                "{} is not a band of {}: it is a band of {:?}",
                file.display(),
                path.display(),
                b.source
            )));
        }
        read_bands.push(Band {
            width: b.full.0,
            height: b.full.1,
            first_row: b.first_row,
            image: b.rgb,
            rejected: b.rejected,
            source: b.source,
            filter_seconds: 0.0,
        });
    }
    let image = stitch(&capture, &read_bands)?;
    let (w, h) = (capture.header().width, capture.header().height);
    outputs.stage_bytes(out, &piaf_metrics::encode_exr(out, w, h, &image)?)?;
    if let Some(p) = preview {
        let png = piaf_metrics::encode_png_preview(&p.path, w, h, &image, p.exposure)?;
        outputs.stage_bytes(&p.path, &png)?;
    }
    outputs.commit()?;
    Ok(image)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::filter::filter_capture;
    use piaf_filter::Mixing;
    use piaf_format::random_capture;

    /// Splits of 0..height: one band, equal bands, and uneven ones (odd first rows, a
    /// one-row band), each with its bands given in shuffled order.
    fn splits(height: u32) -> Vec<Vec<Range<u32>>> {
        vec![
            vec![0..height],
            vec![0..height / 2, height / 2..height],
            vec![5..height, 0..1, 1..5],
            vec![3..4, 7..height, 0..3, 4..7],
        ]
    }

    #[test]
    fn stitched_bands_equal_the_whole_filter_bit_for_bit() {
        // Fireflies in many pixels (the brightest cluster of the first and the last
        // layer, where it holds fewer than d = 4 samples, made 100 times brighter), so
        // that noise removal flags some and the energy step spreads them. At 24 spp the
        // last layer's thresholds are graded (16 and 24), and some clusters kept in part.
        let mut data = random_capture(13, 17, 3, 5, 24, 7);
        let n = 13 * 17;
        for p in (0..n).step_by(5).chain((2 * n..3 * n).step_by(3)) {
            let last = data.cluster_index[p + 1] as usize - 1;
            let c = &mut data.clusters[last];
            if c.n_samples() >= 4 {
                continue;
            }
            c.radiance = c.radiance.map(|v| v * 100.0);
            c.irradiance = c.irradiance.map(|v| v * 100.0);
            (c.min, c.max) = (c.min * 100.0, c.max * 100.0);
        }
        data.verify().unwrap();
        let requests = [
            FilterRequest::default(),
            // A density that the window's edge rows often decide.
            FilterRequest {
                density: Some(120),
                sigma: 7,
                ..FilterRequest::default()
            },
            FilterRequest {
                mixing: Mixing::Paper,
                energy_keep: false,
                ..FilterRequest::default()
            },
            // The default, binned mixing places its bins by the light of the whole
            // capture, which a band does not hold; the consistent mixing has none.
            FilterRequest {
                mixing: Mixing::Consistent,
                ..FilterRequest::default()
            },
            FilterRequest {
                mixing: Mixing::Binned,
                rejection: false,
                sigma: 5,
                ..FilterRequest::default()
            },
            // Patches of 5 × 5 pixels reach further than the window.
            FilterRequest {
                patch_radius: 2,
                sigma: 3,
                ..FilterRequest::default()
            },
            FilterRequest {
                mixing: Mixing::Prior(2.0),
                rejection: false,
                sigma: 5,
                ..FilterRequest::default()
            },
            FilterRequest {
                method: FilterMethod::CrossBilateral,
                ..FilterRequest::default()
            },
            FilterRequest {
                method: FilterMethod::None,
                ..FilterRequest::default()
            },
        ];
        let capture = Capture::from_data(&data).unwrap();
        for request in &requests {
            let mut copy = Capture::from_data(&data).unwrap();
            let whole = filter_capture(&mut copy, request).unwrap();
            if request.rejection && request.method == FilterMethod::Poisson {
                assert!(whole.rejection.unwrap().report.n_outlier_clusters > 0);
            }
            if *request == FilterRequest::default() {
                let shares = copy.keep_shares().expect("graded at 24 spp");
                assert!(
                    shares.iter().any(|&s| s > 0.0 && s < 1.0),
                    "some clusters kept in part"
                );
            }
            for split in splits(17) {
                let bands: Vec<Band> = split
                    .iter()
                    .map(|rows| filter_band(&capture, request, rows.clone()).unwrap())
                    .collect();
                assert_eq!(
                    bands.iter().any(|b| b.rejected.is_some()),
                    whole.energy.is_some(),
                    "{request:?}"
                );
                let stitched = stitch(&capture, &bands).unwrap();
                let differs = stitched
                    .iter()
                    .zip(&whole.image)
                    .position(|(a, b)| a.map(f32::to_bits) != b.map(f32::to_bits));
                assert_eq!(
                    differs, None,
                    "first differing pixel; {request:?}, {split:?}"
                );
            }
        }
    }

    /// A farm's driver works the binned mixing's bin scales out once and gives them to
    /// every band: the stitched bands are the whole filter's image; a band given other
    /// scales is refused beside the others, and scales of another layer count are an
    /// error.
    #[test]
    fn bands_given_the_whole_captures_bin_scales_equal_the_whole_filter() {
        let data = random_capture(11, 15, 3, 5, 24, 9);
        let capture = Capture::from_data(&data).unwrap();
        let request = FilterRequest::default();
        assert_eq!(request.mixing, Mixing::Binned);
        let whole = filter_capture(&mut Capture::from_data(&data).unwrap(), &request).unwrap();
        let scales = piaf_filter::BinScales::of(&capture);
        let given = |rows: Range<u32>, scales: &piaf_filter::BinScales| {
            filter_band_with_bin_scales(&capture, &request, rows, Some(scales))
        };
        let bands = [
            given(0..6, &scales).unwrap(),
            given(6..15, &scales).unwrap(),
        ];
        assert_eq!(
            bands[0].source,
            filter_band(&capture, &request, 0..6).unwrap().source
        );
        let stitched = stitch(&capture, &bands).unwrap();
        assert!(
            stitched
                .iter()
                .zip(&whole.image)
                .all(|(a, b)| a.map(f32::to_bits) == b.map(f32::to_bits))
        );
        let bottoms = scales.log2_bottoms();
        let other = piaf_filter::BinScales::from_log2_bottoms(
            &bottoms.iter().map(|b| b + 1.0).collect::<Vec<_>>(),
        )
        .unwrap();
        let mixed = [given(0..6, &scales).unwrap(), given(6..15, &other).unwrap()];
        assert!(stitch(&capture, &mixed).is_err());
        let too_few = piaf_filter::BinScales::from_log2_bottoms(&bottoms[..2]).unwrap();
        let e = given(0..6, &too_few).unwrap_err();
        assert!(e.to_string().contains("bin scales for 2 layers"), "{e}");
        assert!(piaf_filter::BinScales::from_log2_bottoms(&[f32::NAN]).is_none());
    }

    #[test]
    fn bands_that_do_not_tile_the_image_are_refused() {
        let data = random_capture(6, 9, 3, 4, 8, 3);
        let capture = Capture::from_data(&data).unwrap();
        let request = FilterRequest::default();
        let band = |rows: Range<u32>| filter_band(&capture, &request, rows).unwrap();
        for (bands, says) in [
            (vec![band(0..4)], "rows 4..9 are missing"),
            (vec![band(0..4), band(3..9)], "rows 3..4 are in two bands"),
            (vec![band(0..4), band(5..9)], "rows 4..5 are missing"),
            (vec![band(5..9)], "rows 0..5 are missing"),
            (vec![], "no bands"),
        ] {
            let e = stitch(&capture, &bands).unwrap_err();
            assert!(e.to_string().contains(says), "{e}");
        }
        let other = FilterRequest {
            sigma: 5,
            ..request
        };
        let mixed = [band(0..4), filter_band(&capture, &other, 4..9).unwrap()];
        assert!(
            stitch(&capture, &mixed)
                .unwrap_err()
                .to_string()
                .contains("different")
        );
        #[allow(clippy::reversed_empty_ranges)]
        for bad in [0..0, 4..2, 0..10] {
            let e = filter_band(&capture, &request, bad).unwrap_err();
            assert_eq!(e.kind(), crate::ErrorKind::Parameter, "{e}");
        }
        assert_eq!(parse_rows("2..7").unwrap(), 2..7);
        assert!(parse_rows("2-7").is_err());
        assert!(parse_rows("..7").is_err());
    }

    /// A band reads its rows and halo only: damage elsewhere does not reach it.
    #[test]
    fn a_band_reads_only_its_halo() {
        let mut data = random_capture(6, 24, 3, 4, 8, 5);
        // Damage the last row's first pixel: a NaN sum, which verify rejects.
        let p = 23 * 6;
        let i = data.cluster_index[p] as usize;
        data.clusters[i].radiance[0] = f32::NAN;
        let capture = Capture::from_bytes(&data.to_bytes().unwrap()).unwrap();
        assert!(capture.verify().is_err());
        // σ = 11 and 3 × 3 patches: a halo of 5 + 1 rows for the filter, 5 for noise
        // removal.
        let request = FilterRequest::default();
        assert_eq!(band_halo(&request).unwrap(), 11);
        assert!(filter_band(&capture, &request, 0..12).is_ok());
        let e = filter_band(&capture, &request, 0..13).unwrap_err();
        assert!(e.to_string().contains("rows 0..24"), "{e}");
    }
}
