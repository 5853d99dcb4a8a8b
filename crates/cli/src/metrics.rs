//! `piaf metrics`: every error metric of an image against a reference (EXR files).

use std::path::Path;

use anyhow::{Context, Result, bail};
use piaf_eval::{ImageRef, Metrics};

use crate::output::{print_stdout, read_exr};

pub fn run(test: &Path, reference: &Path, json: bool) -> Result<()> {
    let (tw, th, t) = read_exr(test).with_context(|| format!("reading {}", test.display()))?;
    let (rw, rh, r) =
        read_exr(reference).with_context(|| format!("reading {}", reference.display()))?;
    if (tw, th) != (rw, rh) {
        bail!(
            "{} is {tw} × {th} and {} is {rw} × {rh}: the images must be the same size",
            test.display(),
            reference.display()
        );
    }
    let (w, h) = (tw as usize, th as usize);
    let m = Metrics::compute(&ImageRef::new(w, h, &t), &ImageRef::new(w, h, &r));
    let bad = t
        .iter()
        .flatten()
        .filter(|v| !v.is_finite() || **v < 0.0)
        .count();
    if json {
        let value = serde_json::json!({
            "test": test.display().to_string(),
            "reference": reference.display().to_string(),
            "width": w,
            "height": h,
            "metrics": m,
            "non_finite_or_negative_values": bad,
        });
        print_stdout(&format!("{}\n", serde_json::to_string_pretty(&value)?))?;
    } else {
        let mut text = format!(
            "test       {}\nreference  {} ({w} × {h})\nrelMSE     {:.6}   (ε = 0.01)\nSMAPE      {:.6}\nPSNR       {:.3} dB (displayed image)\nSSIM       {:.6}   (displayed luma)\nFLIP       {:.6}   (HDR-FLIP, mean)\n",
            test.display(),
            reference.display(),
            m.rel_mse,
            m.smape,
            m.psnr_db,
            m.ssim,
            m.flip
        );
        if bad > 0 {
            text += &format!("warning    {bad} non-finite or negative values in the test image\n");
        }
        print_stdout(&text)?;
    }
    Ok(())
}
