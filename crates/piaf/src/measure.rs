//! `metrics` and `merge`: every error metric of an image against a reference; and the
//! captures of one scene rendered with different seeds joined into one.

use std::path::Path;

use piaf_format::Capture;
use piaf_metrics::{ImageRef, Metrics, read_exr};
use piaf_tracer::{MergeError, merge_captures};
use serde::Serialize;

use crate::error::{Context, Error, Result};
use crate::open::ReadMode;
use crate::outputs::{FileKind, OutputSet};

/// What `piaf metrics` shows.
#[derive(Debug, Clone, Serialize)]
pub struct Measurement {
    pub test: String,
    pub reference: String,
    pub width: usize,
    pub height: usize,
    pub metrics: Metrics,
    /// NaN, infinite or negative channel values in the test image.
    pub non_finite_or_negative_values: usize,
}

/// Measures the EXR `test` against the EXR `reference`, of the same size.
pub fn measure(test: &Path, reference: &Path) -> Result<Measurement> {
    for path in [test, reference] {
        if crate::open::image_kind(path) == Some("a PNG") {
            return Err(Error::input(format!(
                "{} is a PNG image; metrics reads linear EXR images (a PNG is clamped and tone-mapped)",
                path.display()
            )));
        }
    }
    let (tw, th, t) = read_exr(test).with_context(|| format!("reading {}", test.display()))?;
    let (rw, rh, r) =
        read_exr(reference).with_context(|| format!("reading {}", reference.display()))?;
    let (test, reference) = (test.display().to_string(), reference.display().to_string());
    measure_pixels(
        &NamedImage {
            name: &test,
            width: tw,
            height: th,
            pixels: &t,
        },
        &NamedImage {
            name: &reference,
            width: rw,
            height: rh,
            pixels: &r,
        },
    )
}

/// An image in memory, linear RGB, row 0 at the top, with the name results and errors
/// give it.
#[derive(Debug, Clone, Copy)]
pub struct NamedImage<'a> {
    pub name: &'a str,
    pub width: u32,
    pub height: u32,
    pub pixels: &'a [[f32; 3]],
}

/// [`measure`] of images already in memory, of the same size.
pub fn measure_pixels(test: &NamedImage, reference: &NamedImage) -> Result<Measurement> {
    for i in [test, reference] {
        if i.pixels.len() as u64 != i.width as u64 * i.height as u64 {
            return Err(Error::parameter(format!(
                "{} has {} pixels, not {} × {}",
                i.name,
                i.pixels.len(),
                i.width,
                i.height
            )));
        }
    }
    let (t, r) = (test, reference);
    if (t.width, t.height) != (r.width, r.height) {
        return Err(Error::input(format!(
            "{} is {} × {} and {} is {} × {}: the images must be the same size",
            t.name, t.width, t.height, r.name, r.width, r.height
        )));
    }
    let (w, h) = (t.width as usize, t.height as usize);
    Ok(Measurement {
        test: t.name.to_string(),
        reference: r.name.to_string(),
        width: w,
        height: h,
        metrics: Metrics::compute(
            &ImageRef::new(w, h, t.pixels),
            &ImageRef::new(w, h, r.pixels),
        ),
        non_finite_or_negative_values: piaf_metrics::bad_values(t.pixels),
    })
}

/// What a merge wrote.
#[derive(Debug, Clone)]
pub struct Merged {
    pub n_captures: usize,
    pub spp: u32,
    /// The seeds of the merged renders, as the header records them.
    pub seeds: String,
}

/// Merges the captures at `paths` (each verified first) into `out`.
pub fn merge(paths: &[&Path], out: &Path, read: ReadMode) -> Result<Merged> {
    let mut outputs = OutputSet::new(paths);
    outputs.plan("--out", out, FileKind::Capture)?;
    let opened: Vec<Capture> = paths
        .iter()
        .map(|path| {
            let c = read.open(path, false)?;
            c.verify()?;
            Ok(c)
        })
        .collect::<Result<_>>()?;
    let refs: Vec<&Capture> = opened.iter().collect();
    let name = |index: usize| paths[index - 1].display().to_string();
    let merged = merge_captures(&refs).map_err(|e| match &e {
        MergeError::Capture { index, source } => {
            Error::input(format!("{} cannot be merged: {source}", name(*index)))
        }
        MergeError::Mismatch { index, what } => Error::input(format!(
            "{} is not a render of the same scene and settings as {}: {what}",
            name(*index),
            name(1)
        )),
        _ => Error::from(e),
    })?;
    outputs.stage_file(
        merged
            .stage(out)
            .with_context(|| format!("writing the merged capture {}", out.display()))?,
    );
    outputs.commit()?;
    Ok(Merged {
        n_captures: opened.len(),
        spp: merged.header.samples_per_pixel,
        seeds: merged
            .header
            .metadata
            .get("merged seeds")
            .map_or("?".into(), String::clone),
    })
}

/// Writes the per-pixel HDR-FLIP map of the EXR `test` against the EXR `reference` as a
/// false-coloured PNG with a colour bar (0 on the left, 1 on the right), as FLIP's own
/// tool shows it.
pub fn write_error_map(test: &Path, reference: &Path, out: &Path) -> Result<()> {
    let mut outputs = OutputSet::new(&[test, reference]);
    outputs.plan("--error-map", out, FileKind::Png)?;
    let (tw, th, t) = read_exr(test).with_context(|| format!("reading {}", test.display()))?;
    let (rw, rh, r) =
        read_exr(reference).with_context(|| format!("reading {}", reference.display()))?;
    if (tw, th) != (rw, rh) {
        return Err(Error::input(format!(
            "{} is {tw} × {th} and {} is {rw} × {rh}: the images must be the same size",
            test.display(),
            reference.display()
        )));
    }
    let (w, h) = (tw as usize, th as usize);
    let flip = piaf_metrics::hdr_flip(&ImageRef::new(w, h, &t), &ImageRef::new(w, h, &r));
    let (mw, mh, rgb) = piaf_metrics::error_map_image(&flip.map, tw, th);
    outputs.stage_bytes(out, &piaf_metrics::encode_png_rgb8(out, mw, mh, rgb)?)?;
    outputs.commit()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ErrorKind;

    #[test]
    fn images_in_memory_are_measured_and_checked_for_size() {
        let pixels: Vec<[f32; 3]> = (0..64).map(|i| [i as f32 / 64.0, 0.5, 2.0]).collect();
        let a = NamedImage {
            name: "a",
            width: 8,
            height: 8,
            pixels: &pixels,
        };
        let m = measure_pixels(&a, &a).unwrap();
        assert_eq!((m.test.as_str(), m.width, m.metrics.rel_mse), ("a", 8, 0.0));
        let b = NamedImage {
            name: "b",
            width: 4,
            height: 16,
            ..a
        };
        let e = measure_pixels(&a, &b).unwrap_err();
        assert_eq!(e.kind(), ErrorKind::Input);
        assert_eq!(
            e.to_string(),
            "a is 8 × 8 and b is 4 × 16: the images must be the same size"
        );
        let c = NamedImage { width: 9, ..a };
        assert_eq!(
            measure_pixels(&c, &a).unwrap_err().kind(),
            ErrorKind::Parameter
        );
    }
}
