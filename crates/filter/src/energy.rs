//! Keeping the energy noise removal drops: the radiance of the outlier clusters is
//! spread back over the filtered image as a smooth, additive glow in its own colour,
//! over a neighbourhood wide enough that no firefly comes back as a spot, so that the
//! image keeps the path-traced image's brightness without its fireflies.
//!
//! In the spirit of Zirr, Hanika & Dachsbacher, "Re-weighting Firefly Samples for
//! Improved Finite-Sample Monte Carlo Estimates" (Computer Graphics Forum, 2018): a
//! sample keeps its energy where enough similar samples support it, and what it carries
//! beyond that is spread over a neighbourhood instead of being thrown away. Noise
//! removal (Doidge & Jones, "Probabilistic Illumination-Aware Filtering for Monte Carlo
//! Rendering", §4.2, Algorithm 1, and piaf's radiance test) has already decided which
//! clusters lack support; this module only decides where their energy goes.
//!
//! **What is spread.** e(q), per pixel and channel: what the outliers added to the
//! path-traced pixel beyond what the filter puts in their place. The Poisson filter
//! estimates a pixel layer's light as a mean over samples, so that the samples noise
//! removal takes out are replaced by the mean of the others, not by nothing: of the
//! outliers' Σ R / n (n the pixel's sample count) the filter has already kept
//! (n_out / n) · m, m the mean radiance of the layer's other samples at q. So, per
//! layer, e = Σ_out R / n − (n_out / n) · m. Where that is negative (in a channel: the
//! flagged samples darker than the kept ones, whose mean then raised the pixel) e is 0:
//! taking light back from the neighbours could make them negative. With a window of one
//! pixel and bright outliers (fireflies) the image then has the path-traced image's
//! energy exactly (`a_one_pixel_window_keeps_the_path_traced_energy`). Counted in full,
//! e gave `spheres` at σ = 1, 16 spp, 1.117 × the reference's mean luminance against
//! the path-traced image's 0.969 (1.003 now: at σ = 1 with d = 16 noise removal flags
//! 13 % of the samples, dark ones too); at σ = 11 and 16 spp the share replaced is
//! 0.1–3 % of e (`water` 0.1 %, `spheres` 1 %, `bars` 1.3 %, `cornell` 3 %). OIDN's
//! input, from which the outliers are only taken out, spreads them in full
//! ([`rejected_radiance_with_layers`]).
//!
//! **Where it goes: where the other fireflies are.** Rare bright paths (caustics, light
//! through glass or water) are a light transport of their own: where they land is not
//! where the kept light is. Spreading e in proportion to the filtered image (a
//! multiplicative gain) put the rejected light of `water` on the brightly lit pool
//! floor instead of the dim walls it came from, and made the image worse than dropping
//! it; spreading it additively, in the fireflies' own colour, made it better
//! (docs/filter.md, "Keeping the energy noise removal drops"). So the rejected energy
//! is treated as a density of its own and estimated by a kernel whose width adapts to
//! the support (a sample-point, or variable-kernel, estimator): a firefly is spread
//! with a Gaussian of σ = `spread_px` if the rejected energy within 2σ of it is at
//! least `support` times its own, scaled by the share of that box's pixels that
//! receive light (w below), else with 2σ, 4σ, … and, past the image's size, evenly
//! over the whole image. The scale makes the test one of density over the surface: a
//! caustic along the image's edge or beside the void, whose box is half empty, has as
//! much support as one in the open. Where many fireflies land (a caustic the kept samples
//! missed) the light comes back where it belongs, softened; a lone firefly, which no
//! neighbour supports, becomes an imperceptible lift of the whole image instead of a
//! blob.
//!
//! **Kept exactly.** The energy of q is scattered to every pixel p with the share
//! M(p, q)·w(p) / Σ_p′ M(p′, q)·w(p′), M the blur and w(p) = 1 on pixels whose first
//! hit is a surface that reflects light (0 where no sample hit anything, since light
//! does not land on the background, and where every first hit is a black texel, which
//! reflects none). Pixel p then receives
//!
//! ```text
//! added(p) = w(p) · (M a)(p),   a(q) = e(q) / (M w)(q)
//! ```
//!
//! two blurs per width, and Σ_p added(p) = Σ_q e(q) per channel (M is symmetric),
//! whatever the kernel's truncation at the image border. M is a Gaussian approximated
//! by three box passes per axis, from prefix sums, so any width costs the same.
//!
//! The capture is only read; nothing is written but `filtered`, and only where energy
//! lands. With no outlier flagged (or no rejected energy), `filtered` is left bit for
//! bit as it was.

use piaf_format::Capture;
use rayon::prelude::*;

use crate::params::FilterError;

/// Parameters of the energy step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EnergyParams {
    /// Standard deviation in pixels of the narrowest spread, > 0 (the Gaussian is
    /// approximated by three box passes per axis). Each firefly that lacks support at
    /// one width is tried at twice it. Default 8.
    pub spread_px: f32,
    /// The support a firefly needs to be spread at a width: the rejected luminance
    /// within twice that width of it (its own included), at least this many times its
    /// own times the share of that box's pixels that receive light, ≥ 1. Default 8: a
    /// firefly may carry at most an eighth of the rejected light of a box of surface
    /// it is spread with.
    pub support: f32,
}

impl Default for EnergyParams {
    fn default() -> Self {
        Self {
            spread_px: 8.0,
            support: 8.0,
        }
    }
}

impl EnergyParams {
    pub fn check(&self) -> Result<(), FilterError> {
        if !(self.spread_px.is_finite() && self.spread_px > 0.0) {
            return Err(FilterError::Params(format!(
                "energy spread = {} px must be a positive number",
                self.spread_px
            )));
        }
        if !(self.support.is_finite() && self.support >= 1.0) {
            return Err(FilterError::Params(format!(
                "energy support = {} must be a number ≥ 1",
                self.support
            )));
        }
        Ok(())
    }
}

/// Where the rejected energy went, as sums of per-pixel luminance (divide by the pixel
/// count for the image's mean).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct EnergyReport {
    /// The luminance of the outlier clusters.
    pub rejected: f64,
    /// Put back with the narrowest spread.
    pub restored_local: f64,
    /// Put back with a wider spread, or evenly over the image.
    pub restored_wide: f64,
    /// Not put back: no sample of the image hit a surface that reflects light.
    pub lost: f64,
}

/// Spreads the energy of `capture`'s outlier clusters back over `filtered` (the
/// filter's image of that capture, row 0 at the top): [`spread_rejected`] of
/// [`rejected_radiance_by_layer`].
pub fn keep_energy(
    capture: &Capture,
    filtered: &mut [[f32; 3]],
    params: &EnergyParams,
) -> Result<EnergyReport, FilterError> {
    capture.check_cluster_index()?;
    spread_rejected(
        capture,
        filtered,
        &rejected_radiance_by_layer(capture),
        params,
    )
}

/// Spreads `rejected` (e(p) of the module doc per layer, [`rejected_radiance_by_layer`]
/// of `capture` or of its bands put together: one image per layer of the capture) back
/// over `filtered`. Each layer's light is spread on its own, with its own support. The
/// narrowest width lands on the pixels that saw a surface that reflects light
/// (`receivers`), as do the wider ones of the layers of longer paths; those of the
/// layers of direct light and one bounce (`at_most_one_bounce`) land there in
/// proportion to `filtered`'s luminance (as it was before any light was added). A
/// firefly of such short paths is light like the kept light around it, a light
/// sampled by a rare direction, and belongs where that light is, not in the shadows
/// between; one of longer paths is a caustic's, which lands where the kept light does
/// not (docs/filter.md, "Each layer on its own"). Of the capture only the header,
/// the first-hit depth and the texture terms are read. A tiled filter filters bands and
/// keeps their e per layer, and spreads it once over the stitched image, which then
/// equals the whole filter's.
pub fn spread_rejected(
    capture: &Capture,
    filtered: &mut [[f32; 3]],
    rejected: &[Vec<[f32; 3]>],
    params: &EnergyParams,
) -> Result<EnergyReport, FilterError> {
    params.check()?;
    let h = capture.header();
    let size = (h.width as usize, h.height as usize);
    check_pixels("image", filtered.len(), size, "the capture")?;
    if rejected.len() != h.n_layers() {
        return Err(FilterError::Params(format!(
            "the rejected energy has {} layers, the capture {}",
            rejected.len(),
            h.n_layers()
        )));
    }
    for layer in rejected {
        check_pixels("rejected energy", layer.len(), size, "the capture")?;
    }
    if rejected.iter().flatten().all(|e| *e == [0.0; 3]) {
        return Ok(EnergyReport::default());
    }
    let surface = receivers(capture);
    let lit: Vec<f64> = surface
        .par_iter()
        .zip(&*filtered)
        .map(|(w, f)| w * luminance_f64(&f.map(f64::from)).max(0.0))
        .collect();
    let follows_the_image = at_most_one_bounce(h);
    let rejected: Vec<Vec<[f64; 3]>> = rejected
        .iter()
        .map(|l| l.par_iter().map(|e| e.map(f64::from)).collect())
        .collect();
    // The layers whose wide spreads follow the image, then the others: each group's
    // light placed at one width is scattered at once. The two groups are spread side by
    // side (each is many short parallel steps with a little serial work between, which
    // left a core idle a third of the time at 1024²), then added in this order.
    let group = |follows: bool| -> Vec<&[[f64; 3]]> {
        rejected
            .iter()
            .zip(&follows_the_image)
            .filter(|(e, f)| **f == follows && e.iter().any(|e| *e != [0.0; 3]))
            .map(|(e, _)| e.as_slice())
            .collect()
    };
    let spread_group = |group: Vec<&[[f64; 3]]>, wide: &[f64]| {
        (!group.is_empty()).then(|| spread(&group, &surface, wide, size, params))
    };
    let (short, long) = rayon::join(
        || spread_group(group(true), &lit),
        || spread_group(group(false), &surface),
    );
    let mut added = vec![[0.0f64; 3]; size.0 * size.1];
    let mut report = EnergyReport::default();
    for (group_added, r) in [short, long].into_iter().flatten() {
        added
            .par_iter_mut()
            .zip(&group_added)
            .for_each(|(a, g)| (0..3).for_each(|ch| a[ch] += g[ch]));
        report.rejected += r.rejected;
        report.restored_local += r.restored_local;
        report.restored_wide += r.restored_wide;
        report.lost += r.lost;
    }
    filtered.par_iter_mut().zip(&added).for_each(|(f, a)| {
        if *a != [0.0; 3] {
            *f = [0, 1, 2].map(|ch| f[ch] + a[ch] as f32);
        }
    });
    Ok(report)
}

/// Per layer: whether it holds only light of path vertices 1 and 2, direct light and
/// light after one bounce (the paper's first two layers; not its v ≥ 3).
fn at_most_one_bounce(header: &piaf_format::CaptureHeader) -> Vec<bool> {
    header
        .layers
        .iter()
        .map(|l| l.last_vertex.is_some_and(|v| v <= 2))
        .collect()
}

/// w(p) of the module doc: 1 where p's samples can carry light off a surface
/// ([`reflecting_pixels`]), 0 elsewhere. Rejected light put on a black texel, whose
/// reference is black, is a pale haze on black, which HDR-FLIP scores near its worst
/// (`spheres`' black mortar, 1 % of the image: docs/filter.md, "Not on black texels").
fn receivers(capture: &Capture) -> Vec<f64> {
    reflecting_pixels(capture)
        .into_par_iter()
        .map(|r| if r { 1.0 } else { 0.0 })
        .collect()
}

/// Per pixel: whether some sample of it met a surface that reflects light. That is
/// where the first hit is a surface (depth > 0) and some layer's texture term T is not
/// black. T is f_t(x_d) · Π_{n<d} f_t(n) f_s(n) averaged over the samples, so it is 0
/// in every layer exactly where every sample's first non-specular vertex x_d is a black
/// texel (a black light's surface included) or there is none (a mirror that sees only
/// the void): then every layer's radiance is 0 too, and the pixel holds only the
/// emission its samples saw, directly or in a mirror.
pub(crate) fn reflecting_pixels(capture: &Capture) -> Vec<bool> {
    let n = capture.header().n_pixels();
    let textures = capture.texture();
    let layers = textures.len() / n.max(1);
    capture
        .depth()
        .par_iter()
        .enumerate()
        .map(|(p, &d)| d > 0.0 && (0..layers).any(|l| textures[l * n + p].iter().any(|&t| t > 0.0)))
        .collect()
}

/// e(p) per channel and layer after the Poisson filter (the module doc, "What is
/// spread"): Σ over the layer's outlier clusters of R / the pixel's sample count n (of a
/// cluster kept in part, `Capture::keep_shares`, the share not kept), less (n_out / n)
/// · the mean radiance of its kept samples, and at least 0; rounded to f32
/// (the precision a band's e is kept in between tiled filtering and stitching). Each
/// pixel's e is its own clusters' alone.
pub fn rejected_radiance_by_layer(capture: &Capture) -> Vec<Vec<[f32; 3]>> {
    (0..capture.header().n_layers())
        .map(|layer| to_f32(layer_rejected_radiance(capture, layer, Removal::Replaced)))
        .collect()
}

/// For an image the outliers are only taken out of (OIDN's input): e(p) per layer,
/// Σ over the layer's outlier clusters of R / the pixel's sample count, and with it
/// e(p) of the whole pixel, summed over the layers in f64 and then rounded to f32 (what
/// [`split_by_support`] tests), from one pass over the clusters.
pub fn rejected_radiance_with_layers(capture: &Capture) -> (Vec<[f32; 3]>, Vec<Vec<[f32; 3]>>) {
    let h = capture.header();
    let mut total = vec![[0.0f64; 3]; h.n_pixels()];
    let layers = (0..h.n_layers())
        .map(|layer| {
            let e = layer_rejected_radiance(capture, layer, Removal::TakenOut);
            for (t, l) in total.iter_mut().zip(&e) {
                (0..3).for_each(|ch| t[ch] += l[ch]);
            }
            to_f32(e)
        })
        .collect();
    (to_f32(total), layers)
}

fn to_f32(e: Vec<[f64; 3]>) -> Vec<[f32; 3]> {
    e.into_iter().map(|e| e.map(|v| v as f32)).collect()
}

/// What became of the outliers' samples in the image their light is spread over.
#[derive(Clone, Copy, PartialEq)]
enum Removal {
    /// Taken out: the image holds the other samples' Σ R / n.
    TakenOut,
    /// Replaced by the mean of the other samples, as the Poisson filter's mean over
    /// samples does.
    Replaced,
}

/// One layer's e(p) in f64: Σ over its outlier clusters of R / the pixel's sample
/// count n, less, where they were `Removal::Replaced`, (n_out / n) · the mean radiance
/// of the pixel layer's kept samples (those the filter uses), at least 0; where they
/// were replaced, of a cluster kept in part only the share not kept. Clusters with
/// a non-finite radiance are left out (as the filter leaves them out), negative
/// channels count as 0.
fn layer_rejected_radiance(capture: &Capture, layer: usize, removal: Removal) -> Vec<[f64; 3]> {
    let counts = capture.sample_count();
    let clusters = capture.layer_clusters(layer);
    let shares = capture.keep_shares();
    let finite = |c: &piaf_format::ClusterStatistics| c.radiance.iter().all(|v| v.is_finite());
    let mut e = vec![[0.0f64; 3]; capture.header().n_pixels()];
    e.par_iter_mut().enumerate().for_each(|(p, e)| {
        if counts[p] == 0 {
            return;
        }
        let n = counts[p] as f64;
        // What share of each cluster the image keeps: the Poisson filter keeps a share
        // of those noise removal kept in part (`Capture::keep_shares`); OIDN's input
        // takes every flagged cluster out whole.
        let shares = match removal {
            Removal::Replaced => shares.map(|s| &s[clusters.range(p)]),
            Removal::TakenOut => None,
        };
        let kept_share = |k: usize, c: &piaf_format::ClusterStatistics| {
            piaf_format::kept_share(c, shares.map(|s| s[k])) as f64
        };
        let own = clusters.of(p);
        let mut n_out = 0.0f64;
        for (k, c) in own
            .iter()
            .enumerate()
            .filter(|(_, c)| c.is_outlier() && finite(c))
        {
            let gone = 1.0 - kept_share(k, c);
            n_out += gone * c.n_samples() as f64;
            for (e, r) in e.iter_mut().zip(c.radiance) {
                *e += gone * r.max(0.0) as f64 / n;
            }
        }
        if removal == Removal::Replaced && n_out > 0.0 {
            let (mut kept, mut n_kept) = ([0.0f64; 3], 0.0f64);
            for (k, c) in own
                .iter()
                .enumerate()
                .filter(|(_, c)| c.n_samples() > 0 && finite(c))
            {
                let share = kept_share(k, c);
                n_kept += share * c.n_samples() as f64;
                (0..3).for_each(|ch| kept[ch] += share * c.radiance[ch].max(0.0) as f64);
            }
            if n_kept > 0.0 {
                let share = n_out / n / n_kept;
                (0..3).for_each(|ch| e[ch] = (e[ch] - share * kept[ch]).max(0.0));
            }
        }
    });
    e
}

/// `piaf_format::luminance` in f64, so that the report's sums add up to the digit.
fn luminance_f64(rgb: &[f64; 3]) -> f64 {
    0.2126 * rgb[0] + 0.7152 * rgb[1] + 0.0722 * rgb[2]
}

/// What each pixel receives of the layers `rejected` (each an e per pixel), each layer
/// spread with the support-adaptive widths of the module doc by its own support, and
/// the report: at the narrowest width over the pixels of weight `surface` (0 or 1), at
/// the wider ones and evenly over those of weight `wide` (≥ 0, 0 wherever `surface`
/// is). The layers' light placed at one width is scattered together (the scatter is
/// linear in it), so that a width costs two blurs however many layers there are.
fn spread(
    rejected: &[&[[f64; 3]]],
    surface: &[f64],
    wide: &[f64],
    size: (usize, usize),
    params: &EnergyParams,
) -> (Vec<[f64; 3]>, EnergyReport) {
    let n = surface.len();
    let energy: Vec<Vec<f64>> = rejected
        .iter()
        .map(|layer| layer.par_iter().map(luminance_f64).collect())
        .collect();
    let mut report = EnergyReport {
        rejected: energy.iter().flatten().sum(),
        ..EnergyReport::default()
    };
    let support: Vec<Support> = energy
        .iter()
        .map(|e| Support::of(e, surface, size))
        .collect();
    // The fireflies not yet spread, per layer.
    let mut waiting: Vec<Vec<bool>> = energy
        .iter()
        .map(|e| e.iter().map(|&e| e > 0.0).collect())
        .collect();
    let mut added = vec![[0.0f64; 3]; n];
    let mut sigma = params.spread_px as f64;
    let mut narrowest = true;
    // Widths until one box pass spans the image; past that, the even spread, which is
    // the limit of ever wider kernels.
    let mut buffers = Buffers::default();
    while box_radius(sigma) < size.0.max(size.1) && waiting.iter().flatten().any(|&w| w) {
        let source = &mut buffers.source;
        source.clear();
        source.resize(n, [0.0; 3]);
        // The (layer, pixel) of each firefly placed at this width.
        let mut placing = Vec::new();
        for (l, layer) in rejected.iter().enumerate() {
            // Each pixel's test reads only the integral images: all of them at once.
            let holds: Vec<bool> = (0..n)
                .into_par_iter()
                .map(|q| waiting[l][q] && support[l].holds(q, energy[l][q], sigma, params.support))
                .collect();
            for q in (0..n).filter(|&q| holds[q]) {
                (0..3).for_each(|ch| source[q][ch] += layer[q][ch]);
                waiting[l][q] = false;
                placing.push((l, q));
            }
        }
        let placed = if placing.is_empty() {
            0.0
        } else {
            let weights = if narrowest { surface } else { wide };
            scatter(
                &mut buffers,
                &placing,
                &mut waiting,
                &mut added,
                weights,
                size,
                sigma,
            )
        };
        if narrowest {
            report.restored_local = placed;
            narrowest = false;
        } else {
            report.restored_wide += placed;
        }
        sigma *= 2.0;
    }
    let mut remainder = [0.0f64; 3];
    for (layer, waiting) in rejected.iter().zip(&waiting) {
        for q in (0..n).filter(|&q| waiting[q]) {
            (0..3).for_each(|ch| remainder[ch] += layer[q][ch]);
        }
    }
    let left = luminance_f64(&remainder);
    // Evenly by `wide`, or by `surface` where `wide` is 0 everywhere (a black image).
    let even = if wide.iter().sum::<f64>() > 0.0 {
        wide
    } else {
        surface
    };
    let area: f64 = even.iter().sum();
    if area > 0.0 {
        added
            .par_iter_mut()
            .zip(even)
            .for_each(|(a, w)| (0..3).for_each(|ch| a[ch] += w * remainder[ch] / area));
        report.restored_wide += left;
    } else {
        report.lost = left;
    }
    (added, report)
}

/// Splits `rejected` (e(p) per pixel of `capture`, as [`rejected_radiance_with_layers`]) into the
/// light that has support at the narrowest spread and the rest, each as an image of the
/// same size: a pixel's e is supported where the rejected luminance within
/// 2 × `params.spread_px` of it (its own included) is at least `params.support` times
/// its own, scaled by the share of receiving pixels in that box: the test by which
/// [`spread_rejected`] places light at its narrowest width. Supported light is where
/// other rejected light lands (a caustic); the rest is lone fireflies.
pub fn split_by_support(
    capture: &Capture,
    rejected: &[[f32; 3]],
    params: &EnergyParams,
) -> Result<SupportSplit, FilterError> {
    params.check()?;
    let h = capture.header();
    let size = (h.width as usize, h.height as usize);
    check_pixels("rejected energy", rejected.len(), size, "the capture")?;
    let energy: Vec<f64> = rejected
        .iter()
        .map(|e| luminance_f64(&e.map(f64::from)))
        .collect();
    let support = Support::of(&energy, &receivers(capture), size);
    let sigma = params.spread_px as f64;
    let (mut supported, mut lone) = (
        vec![[0.0f32; 3]; energy.len()],
        vec![[0.0f32; 3]; energy.len()],
    );
    for (q, e) in rejected.iter().enumerate() {
        if energy[q] <= 0.0 {
            continue;
        }
        if support.holds(q, energy[q], sigma, params.support) {
            supported[q] = *e;
        } else {
            lone[q] = *e;
        }
    }
    Ok(SupportSplit { supported, lone })
}

/// An error unless `len`, the pixels of `what`, is the pixel count of `size`, the size of
/// `of`.
fn check_pixels(what: &str, len: usize, size: (usize, usize), of: &str) -> Result<(), FilterError> {
    if len == size.0 * size.1 {
        return Ok(());
    }
    Err(FilterError::Params(format!(
        "the {what} has {len} pixels, {of} {} × {}",
        size.0, size.1
    )))
}

/// Rejected light split by [`split_by_support`], per pixel and channel.
#[derive(Debug, Clone, PartialEq)]
pub struct SupportSplit {
    /// Where other rejected light lands around it.
    pub supported: Vec<[f32; 3]>,
    /// The lone fireflies.
    pub lone: Vec<[f32; 3]>,
}

/// The images [`spread`] reuses from width to width: a fresh image of f64 for every
/// blur faulted in a new page every 4 KB (at 1024², 16 spp, 150 000 of the 370 000 page
/// faults of a `piaf filter`).
#[derive(Default)]
struct Buffers {
    /// The light placed at this width, then its a(q), then M a.
    source: Vec<[f64; 3]>,
    /// (M w)(q).
    reach: Vec<[f64; 1]>,
    blocks_1: Vec<ColumnBlock<1>>,
    blocks_3: Vec<ColumnBlock<3>>,
}

/// Scatters `buffers.source` (the light of the fireflies `placing`, (layer, pixel)) with
/// the blur of standard deviation `sigma` onto the pixels of weight `surface`, adding to
/// `added`; returns the luminance placed. A firefly with no surface pixel within the
/// kernel's reach goes back to `waiting`.
fn scatter(
    buffers: &mut Buffers,
    placing: &[(usize, usize)],
    waiting: &mut [Vec<bool>],
    added: &mut [[f64; 3]],
    surface: &[f64],
    size: (usize, usize),
    sigma: f64,
) -> f64 {
    let Buffers {
        source,
        reach,
        blocks_1,
        blocks_3,
    } = buffers;
    let radius = box_radius(sigma);
    // (M w)(q): how much surface q's kernel reaches.
    reach.clear();
    reach.extend(surface.iter().map(|&w| [w]));
    blur_in_place(reach, size, radius, blocks_1);
    for &(layer, q) in placing {
        if reach[q][0] <= 0.0 {
            source[q] = [0.0; 3];
            waiting[layer][q] = true;
        }
    }
    // Over the placed pixels alone, in the image's order: the others hold +0, which
    // adds nothing, so the sum is that over the whole image.
    let mut at: Vec<usize> = placing.iter().map(|&(_, q)| q).collect();
    at.sort_unstable();
    at.dedup();
    let placed = at.iter().map(|&q| luminance_f64(&source[q])).sum();
    // a(q), then M a in its place.
    source
        .par_iter_mut()
        .zip(&*reach)
        .for_each(|(s, d)| *s = s.map(|v| if v > 0.0 { v / d[0] } else { 0.0 }));
    blur_in_place(source, size, radius, blocks_3);
    added
        .par_iter_mut()
        .zip(&*source)
        .zip(surface)
        .for_each(|((added, t), w)| (0..3).for_each(|ch| added[ch] += w * t[ch]));
    placed
}

/// The support test of the module doc, from integral images of the rejected luminance
/// and of the receivers w.
struct Support {
    light: Integral,
    surface: Integral,
}

impl Support {
    fn of(energy: &[f64], surface: &[f64], size: (usize, usize)) -> Self {
        Self {
            light: Integral::of(energy, size),
            surface: Integral::of(surface, size),
        }
    }

    /// Whether the light `energy` at `p` has support for a spread of `sigma`: the
    /// rejected luminance within 2σ of it (its own included) is at least `support` times
    /// it, times the share of that box's pixels that receive light, and at least twice
    /// it (a firefly on a small island of surface is not its own support). Unscaled, a
    /// box cut by the image's edge or by the void asked a caustic there for the light
    /// of a whole box: `water`'s lit pool rim along the image's bottom lost it to the
    /// wide spreads (docs/filter.md, "Support per pixel of surface").
    fn holds(&self, p: usize, energy: f64, sigma: f64, support: f32) -> bool {
        let reach = (2.0 * sigma).ceil() as usize;
        let side = (2 * reach + 1) as f64;
        let share = self.surface.around(p, reach) / (side * side);
        self.light.around(p, reach) >= (support as f64 * energy * share).max(2.0 * energy)
    }
}

/// Sums over axis-aligned boxes of an image in O(1) each (an integral image).
struct Integral {
    width: usize,
    height: usize,
    /// (width + 1) × (height + 1): the sum over [0, x) × [0, y) at (x, y).
    sums: Vec<f64>,
}

impl Integral {
    fn of(values: &[f64], (width, height): (usize, usize)) -> Self {
        let stride = width + 1;
        let mut sums = vec![0.0f64; stride * (height + 1)];
        // Each row's running sums, rows in parallel, then each row of sums as the one
        // above plus them: the same additions as row by row.
        sums[stride..]
            .par_chunks_mut(stride)
            .zip(values.par_chunks(width))
            .for_each(|(out, row)| {
                let mut sum = 0.0;
                for (o, &v) in out[1..].iter_mut().zip(row) {
                    sum += v;
                    *o = sum;
                }
            });
        for y in 1..height {
            let (above, row) = sums[y * stride..(y + 2) * stride].split_at_mut(stride);
            for (o, &a) in row.iter_mut().zip(&*above) {
                *o += a;
            }
        }
        Self {
            width,
            height,
            sums,
        }
    }

    /// The sum over the pixels within `reach` (Chebyshev distance) of pixel `p`.
    fn around(&self, p: usize, reach: usize) -> f64 {
        let (x, y) = (p % self.width, p / self.width);
        let (x0, y0) = (x.saturating_sub(reach), y.saturating_sub(reach));
        let (x1, y1) = (
            (x + reach + 1).min(self.width),
            (y + reach + 1).min(self.height),
        );
        let at = |x: usize, y: usize| self.sums[y * (self.width + 1) + x];
        at(x1, y1) - at(x1, y0) - at(x0, y1) + at(x0, y0)
    }
}

/// The radius r of one of three box passes whose sum approximates a Gaussian of
/// standard deviation `sigma` (three boxes of width 2r + 1 have variance r(r + 1)).
fn box_radius(sigma: f64) -> usize {
    ((0.25 + sigma * sigma).sqrt() - 0.5).round().max(1.0) as usize
}

/// Three box passes of radius `radius` along rows, then three along columns, of each
/// of the N values of every pixel; values outside the image count as zero and are not
/// written. Each pass is a symmetric operator and the row and column passes commute, so
/// the whole blur is symmetric: what `scatter` spreads with it adds up exactly.
#[cfg(test)]
fn blur<const N: usize>(values: &[[f64; N]], size: (usize, usize), radius: usize) -> Vec<[f64; N]> {
    let mut out = values.to_vec();
    blur_in_place(&mut out, size, radius, &mut Vec::new());
    out
}

/// [`blur`] in place. Rows are blurred in parallel, and so are blocks of
/// `COLUMN_BLOCK` columns, each down its columns side by side (a block's rows are
/// contiguous in the image) in a buffer of `blocks` of its own, the channels at once.
/// The arithmetic per line is [`box_pass`]'s whichever way the line lies, so the values
/// are those of blurring each line on its own.
fn blur_in_place<const N: usize>(
    image: &mut [[f64; N]],
    (w, h): (usize, usize),
    radius: usize,
    blocks: &mut Vec<ColumnBlock<N>>,
) {
    image.par_chunks_mut(w).for_each_init(
        || (vec![[0.0; N]; w], Vec::new()),
        |(line, prefix), row| {
            // A row of +0 stays one (its prefix sums are all +0): `scatter` blurs the
            // light of a few fireflies at its wider widths.
            if row.iter().flatten().all(|v| v.to_bits() == 0) {
                return;
            }
            box_pass(row, prefix, radius, line);
            box_pass(line, prefix, radius, row);
            line.copy_from_slice(row);
            box_pass(line, prefix, radius, row);
        },
    );
    let columns = |b: usize| (b * COLUMN_BLOCK, ((b + 1) * COLUMN_BLOCK).min(w));
    blocks.resize_with(w.div_ceil(COLUMN_BLOCK), ColumnBlock::default);
    let rows: &[[f64; N]] = image;
    blocks.par_iter_mut().enumerate().for_each(|(b, block)| {
        let (x0, x1) = columns(b);
        block.values.clear();
        for y in 0..h {
            block
                .values
                .extend_from_slice(&rows[y * w + x0..y * w + x1]);
        }
        block.other.clear();
        block.other.resize(block.values.len(), [0.0; N]);
        for _ in 0..3 {
            box_pass_columns(
                &block.values,
                &mut block.prefix,
                radius,
                x1 - x0,
                &mut block.other,
            );
            std::mem::swap(&mut block.values, &mut block.other);
        }
    });
    image.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
        for (b, block) in blocks.iter().enumerate() {
            let (x0, x1) = columns(b);
            row[x0..x1].copy_from_slice(&block.values[y * (x1 - x0)..(y + 1) * (x1 - x0)]);
        }
    });
}

/// One block of columns of [`blur_in_place`]: its pixels row after row, a second buffer
/// for the passes to alternate between, and the prefix sums.
#[derive(Default)]
struct ColumnBlock<const N: usize> {
    values: Vec<[f64; N]>,
    other: Vec<[f64; N]>,
    prefix: Vec<[f64; N]>,
}

/// Columns a task of [`blur_in_place`] blurs side by side: a block row of 16 pixels of three
/// f64 is six cache lines, and a block of 1024 rows with its prefix sums fits in L2.
const COLUMN_BLOCK: usize = 16;

/// [`box_pass`] down each of the `width` columns of `lines` (row after row of `width`
/// pixels) at once, into `out`: per column the same additions in the same order.
fn box_pass_columns<const N: usize>(
    lines: &[[f64; N]],
    prefix: &mut Vec<[f64; N]>,
    radius: usize,
    width: usize,
    out: &mut [[f64; N]],
) {
    let n = lines.len() / width;
    prefix.clear();
    prefix.resize(width, [0.0; N]);
    for y in 0..n {
        for x in 0..width {
            let (above, v) = (prefix[y * width + x], lines[y * width + x]);
            prefix.push(std::array::from_fn(|k| above[k] + v[k]));
        }
    }
    let scale = 1.0 / (2 * radius + 1) as f64;
    for y in 0..n {
        let (lo, hi) = (y.saturating_sub(radius), (y + radius + 1).min(n));
        for x in 0..width {
            let (lo, hi) = (&prefix[lo * width + x], &prefix[hi * width + x]);
            out[y * width + x] = std::array::from_fn(|k| (hi[k] - lo[k]) * scale);
        }
    }
}

/// One box pass over `line` into `out`, from prefix sums: a run of zeros sums to
/// exactly zero (a running sum that adds and subtracts would leave rounding residue
/// there). The same arithmetic as [`box_pass_columns`] for one column, kept apart for
/// the rows: that with a width of 1 made the energy step 1.3 × slower at 1024².
fn box_pass<const N: usize>(
    line: &[[f64; N]],
    prefix: &mut Vec<[f64; N]>,
    radius: usize,
    out: &mut [[f64; N]],
) {
    let n = line.len();
    prefix.clear();
    prefix.push([0.0; N]);
    let mut sum = [0.0; N];
    for v in line {
        (0..N).for_each(|k| sum[k] += v[k]);
        prefix.push(sum);
    }
    let scale = 1.0 / (2 * radius + 1) as f64;
    for (i, out) in out.iter_mut().enumerate() {
        let (lo, hi) = (
            &prefix[i.saturating_sub(radius)],
            &prefix[(i + radius + 1).min(n)],
        );
        *out = std::array::from_fn(|k| (hi[k] - lo[k]) * scale);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::FilterParams;
    use crate::poisson::poisson_filter;
    use piaf_format::{
        CaptureBuilder, CaptureHeader, ClusterStatistics, luminance, random_capture,
    };
    use piaf_rejection::{RejectionParams, clear, reject};

    const W: usize = 96;
    const H: usize = 80;
    const SPP: u32 = 16;
    /// A firefly's one sample: R_v of luminance 1000 (I_v twice that).
    const FIREFLY: f32 = 1000.0;
    /// Nine fireflies, two pixels apart around (11, 11).
    const CLUSTER: [(usize, usize); 9] = [
        (9, 9),
        (11, 9),
        (13, 9),
        (9, 11),
        (11, 11),
        (13, 11),
        (9, 13),
        (11, 13),
        (13, 13),
    ];

    /// A 96 × 80 one-layer capture lit from the left (R per sample from 0.05 at the
    /// right edge to 1 at the left), 16 samples per pixel in one cluster; at each of
    /// `fireflies` one sample is replaced by a firefly of luminance 1000, flagged as an
    /// outlier.
    fn firefly_capture(fireflies: &[(usize, usize)]) -> Capture {
        firefly_capture_on(fireflies, |_| false)
    }

    /// [`firefly_capture`] with black texels (T = 0, no radiance, the irradiance as it
    /// was) at the pixels `black` picks.
    fn firefly_capture_on(fireflies: &[(usize, usize)], black: impl Fn(usize) -> bool) -> Capture {
        let mut header = CaptureHeader::with_paper_defaults(W as u32, H as u32);
        header.layers.truncate(1);
        header.samples_per_pixel = SPP;
        let mut b = CaptureBuilder::new(header);
        for p in 0..W * H {
            let r = 0.05 + 0.95 * (1.0 - (p % W) as f32 / (W - 1) as f32);
            let albedo = if black(p) { 0.0 } else { 1.0 };
            let lit = |n: u32| {
                let (r, i) = (albedo * r * n as f32, 2.0 * r * n as f32);
                ClusterStatistics::from_parts([r; 3], [i; 3], 1.8 * r, 2.2 * r, n, false).unwrap()
            };
            let clusters = if fireflies.contains(&(p % W, p / W)) {
                let mut firefly = ClusterStatistics::from_sample([FIREFLY; 3], [2.0 * FIREFLY; 3]);
                firefly.set_outlier(true);
                vec![lit(SPP - 1), firefly]
            } else {
                vec![lit(SPP)]
            };
            let mut radiance = [0.0f32; 3];
            for c in &clusters {
                (0..3).for_each(|ch| radiance[ch] += c.radiance[ch] / SPP as f32);
            }
            b.set_clusters(0, p, &clusters);
            b.radiance[p] = radiance;
            b.sample_count[p] = SPP;
            b.depth[p] = 2.0;
            b.normal[p] = [0.0, 0.0, 1.0];
            b.texture[p] = [0.5 * albedo; 3];
        }
        Capture::from_data(&b.build().unwrap()).unwrap()
    }

    /// The capture with one firefly at (60, 40), flagged by noise removal itself.
    fn lone_firefly() -> Capture {
        let mut capture = firefly_capture(&[(60, 40)]);
        let report = reject(&mut capture, &RejectionParams::paper()).unwrap();
        assert_eq!(report.n_outlier_clusters, 1, "the firefly alone is flagged");
        capture
    }

    fn total_luminance(image: &[[f32; 3]]) -> f64 {
        image.iter().map(|p| luminance(*p) as f64).sum()
    }

    /// The filtered image before and after the energy step.
    fn before_after(capture: &Capture) -> (Vec<[f32; 3]>, Vec<[f32; 3]>, EnergyReport) {
        let filtered = poisson_filter(capture, &FilterParams::paper()).unwrap();
        let mut image = filtered.clone();
        let report = keep_energy(capture, &mut image, &EnergyParams::default()).unwrap();
        (filtered, image, report)
    }

    #[test]
    fn no_outliers_change_nothing() {
        let mut capture = Capture::from_data(&random_capture(23, 17, 3, 6, 12, 5)).unwrap();
        clear(&mut capture).unwrap();
        let (filtered, image, report) = before_after(&capture);
        assert_eq!(report, EnergyReport::default());
        let bits = |i: &[[f32; 3]]| i.iter().flatten().map(|v| v.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&image), bits(&filtered));
    }

    #[test]
    fn the_rejected_energy_is_restored() {
        let firefly = (FIREFLY / SPP as f32) as f64;
        for capture in [
            lone_firefly(),
            firefly_capture(&[(10, 10), (12, 11), (11, 13)]),
        ] {
            let unfiltered = total_luminance(capture.radiance());
            let (filtered, image, report) = before_after(&capture);
            let (before, after) = (total_luminance(&filtered), total_luminance(&image));
            // Noise removal dropped 1000 / 16 = 62.5 per firefly, of about 4000.
            assert!(
                before < unfiltered - 0.9 * firefly,
                "{before} of {unfiltered}"
            );
            assert!(
                (after / unfiltered - 1.0).abs() < 0.01,
                "{after} against {unfiltered} unfiltered ({before} filtered)"
            );
            let restored = report.restored_local + report.restored_wide;
            assert!((restored - report.rejected).abs() < 1e-9 * report.rejected);
            assert!((after - before - restored).abs() < 1e-4 * restored);
        }
    }

    /// A pixel whose every cluster noise removal flagged has, in a window of one pixel,
    /// nothing left to filter: the filter falls back to its path-traced value, without
    /// the flagged light, which the energy step alone puts back. It once kept that light
    /// too, so that at σ = 1 `spheres` (16 spp, 13 % of the samples flagged) had 15 % more
    /// light than its path-traced image.
    #[test]
    fn a_pixel_of_outliers_gives_its_light_once() {
        let (w, h, spp) = (9, 7, 4);
        let mut header = CaptureHeader::with_paper_defaults(w as u32, h as u32);
        header.layers.truncate(1);
        header.samples_per_pixel = spp;
        let mut b = CaptureBuilder::new(header);
        for p in 0..w * h {
            let r = if p == 31 { 50.0 } else { 0.2 + 0.01 * p as f32 };
            let mut c =
                ClusterStatistics::from_parts([r; 3], [2.0 * r; 3], 0.4 * r, 0.6 * r, spp, false)
                    .unwrap();
            c.set_outlier(p == 31);
            b.set_clusters(0, p, &[c]);
            b.radiance[p] = [r / spp as f32; 3];
            b.sample_count[p] = spp;
            b.depth[p] = 2.0;
            b.normal[p] = [0.0, 0.0, 1.0];
            b.texture[p] = [0.5; 3];
        }
        let capture = Capture::from_data(&b.build().unwrap()).unwrap();
        let params = FilterParams {
            window_px: 1,
            ..FilterParams::paper()
        };
        let filtered = poisson_filter(&capture, &params).unwrap();
        assert_eq!(
            filtered[31], [0.0; 3],
            "the flagged light is not in the filtered image"
        );
        let mut image = filtered.clone();
        let report = keep_energy(&capture, &mut image, &EnergyParams::default()).unwrap();
        let (unfiltered, after) = (total_luminance(capture.radiance()), total_luminance(&image));
        assert!(
            (after / unfiltered - 1.0).abs() < 1e-5,
            "{after} against {unfiltered} unfiltered ({report:?})"
        );
    }

    /// With a window of one pixel the Poisson filter gives each pixel layer the mean of
    /// the samples noise removal kept, so that the outliers' share is already filled in
    /// by the others: the energy step then brings the image to the path-traced image's
    /// light exactly, per channel. Spreading the outliers' light in full gave a row of
    /// 96 fireflies sharing their pixels with 15 kept samples 1/16 of those pixels' light
    /// too much (3·10⁻⁴ of the image).
    #[test]
    fn a_one_pixel_window_keeps_the_path_traced_energy() {
        let row: Vec<(usize, usize)> = (0..W).map(|x| (x, 40)).collect();
        let capture = firefly_capture(&row);
        let params = FilterParams {
            window_px: 1,
            ..FilterParams::paper()
        };
        let mut image = poisson_filter(&capture, &params).unwrap();
        keep_energy(&capture, &mut image, &EnergyParams::default()).unwrap();
        for ch in 0..3 {
            let sum = |i: &[[f32; 3]]| i.iter().map(|p| p[ch] as f64).sum::<f64>();
            let (after, unfiltered) = (sum(&image), sum(capture.radiance()));
            assert!(
                (after / unfiltered - 1.0).abs() < 1e-5,
                "channel {ch}: {after} against {unfiltered}"
            );
        }
    }

    /// A firefly kept in part (`Capture::keep_shares`): with a window of one pixel the
    /// filter puts its kept share in its own pixel and the energy step spreads the rest,
    /// so the image still holds the path-traced energy; the filtered image alone holds
    /// the kept share of each firefly's light more than with the fireflies dropped whole.
    #[test]
    fn a_firefly_kept_in_part_gives_its_share_to_the_filter_and_the_rest_to_the_step() {
        let row: Vec<(usize, usize)> = (0..W).map(|x| (x, 40)).collect();
        let mut capture = firefly_capture(&row);
        let params = FilterParams {
            window_px: 1,
            ..FilterParams::paper()
        };
        let dropped = poisson_filter(&capture, &params).unwrap();
        let shares = capture
            .clusters()
            .iter()
            .map(|c| if c.is_outlier() { 1.0 / 3.0 } else { 1.0 })
            .collect();
        capture.set_keep_shares(Some(shares));
        let mut image = poisson_filter(&capture, &params).unwrap();
        let total = |i: &[[f32; 3]], ch: usize| i.iter().map(|p| p[ch] as f64).sum::<f64>();
        for ch in 0..3 {
            // Each firefly's pixel: the filter's mean over its kept samples, SPP − 1 of
            // them and a third of the firefly, against the SPP − 1 alone.
            let gained = total(&image, ch) - total(&dropped, ch);
            let at = 40 * W + 7;
            let (lit, n) = (dropped[at][ch] as f64, (SPP - 1) as f64);
            let expected = (n * lit + FIREFLY as f64 / 3.0) / (n + 1.0 / 3.0) - lit;
            assert!(
                ((image[at][ch] - dropped[at][ch]) as f64 / expected - 1.0).abs() < 1e-3,
                "channel {ch}: {} against {expected}",
                image[at][ch] - dropped[at][ch]
            );
            assert!(gained > 0.9 * W as f64 * expected, "{gained}");
        }
        keep_energy(&capture, &mut image, &EnergyParams::default()).unwrap();
        for ch in 0..3 {
            let (after, unfiltered) = (total(&image, ch), total(capture.radiance(), ch));
            assert!(
                (after / unfiltered - 1.0).abs() < 1e-5,
                "channel {ch}: {after} against {unfiltered}"
            );
        }
    }

    /// A lone firefly has no support (no other rejected light near it), so its 62.5
    /// is spread evenly over the image's 7680 pixels: 0.0081 each. Asserted: no pixel
    /// gains more than 1/2000 of the firefly's own path-traced value (0.031, four times
    /// the even share, against the 0.05 to 1 the pixels hold), and the firefly's pixel
    /// no more than any other: no spike, no blob.
    #[test]
    fn a_lone_firefly_is_spread_not_restored() {
        let firefly = FIREFLY / SPP as f32;
        let (filtered, image, report) = before_after(&lone_firefly());
        assert_eq!(report.restored_local, 0.0, "{report:?}");
        let increase: Vec<f32> = image
            .iter()
            .zip(&filtered)
            .map(|(a, b)| luminance(*a) - luminance(*b))
            .collect();
        let max = increase.iter().copied().fold(0.0f32, f32::max);
        assert!(max < firefly / 2000.0, "largest increase {max}");
        let at = 40 * W + 60;
        assert!(increase[at] <= 1.0001 * increase[0], "{}", increase[at]);
    }

    /// Fireflies that support each other stay where they are, softened: of nine within
    /// a few pixels (each carries a ninth of their light, under the default support's
    /// eighth), with the default σ = 8 px, at least 90 % of the energy lands within
    /// 3σ = 24 px (a Gaussian puts 99 % there, less the border's cut near (11, 11)), and
    /// still no pixel gains more than 1/25 of one firefly's value (2.5): their 562.5
    /// spread over 2π·8² ≈ 400 pixels is 1.4 at the peak, against the 62.5 each
    /// firefly added to its own pixel.
    #[test]
    fn supported_fireflies_stay_local() {
        let firefly = FIREFLY / SPP as f32;
        let (filtered, image, report) = before_after(&firefly_capture(&CLUSTER));
        assert!(
            report.restored_local > 0.999 * report.rejected,
            "{report:?}"
        );
        let mut near = 0.0;
        let mut max = 0.0f32;
        for (p, (a, b)) in image.iter().zip(&filtered).enumerate() {
            let increase = luminance(*a) - luminance(*b);
            max = max.max(increase);
            if (p % W).abs_diff(11) <= 24 && (p / W).abs_diff(11) <= 24 {
                near += increase as f64;
            }
        }
        assert!(
            near > 0.9 * report.rejected,
            "{near} of {}",
            report.rejected
        );
        assert!(max < firefly / 25.0, "largest increase {max}");
    }

    /// Black texels reflect no light, so none of the rejected light lands on them, lone
    /// (the even lift) or supported (the local spread), and the image keeps its energy.
    #[test]
    fn no_energy_lands_on_black_texels() {
        // A black square around the lone firefly and the nine, and a black strip.
        let black = |p: usize| {
            let (x, y) = (p % W, p / W);
            (x.abs_diff(60) <= 6 && y.abs_diff(40) <= 6) || (x.abs_diff(11) <= 3) || y == 70
        };
        let mut lone = firefly_capture_on(&[(60, 40)], black);
        reject(&mut lone, &RejectionParams::paper()).unwrap();
        for capture in [lone, firefly_capture_on(&CLUSTER, black)] {
            let (filtered, image, report) = before_after(&capture);
            assert!(report.rejected > 0.0 && report.lost == 0.0, "{report:?}");
            for p in (0..W * H).filter(|&p| black(p)) {
                assert_eq!(image[p], filtered[p], "black texel {p}");
            }
            let added = total_luminance(&image) - total_luminance(&filtered);
            assert!((added - report.rejected).abs() < 1e-4 * report.rejected);
        }
    }

    /// `spread` keeps every channel's energy exactly and puts none on the background,
    /// on random images with fireflies of every size, for several parameters.
    #[test]
    fn spread_keeps_energy_off_the_background() {
        let (w, h) = (37usize, 29usize);
        let mut state = 12345u64;
        let mut unit = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        for (spread_px, support) in [(1.0, 1.0), (3.0, 4.0), (5.0, 20.0), (100.0, 4.0)] {
            let surface: Vec<f64> = (0..w * h)
                .map(|p| if p % w < 12 { 0.0 } else { 1.0 })
                .collect();
            let rejected: Vec<[f64; 3]> = (0..w * h)
                .map(|_| {
                    if unit() < 0.05 {
                        let e = 50.0 * unit() * unit();
                        [e, e * unit(), e * unit()]
                    } else {
                        [0.0; 3]
                    }
                })
                .collect();
            let params = EnergyParams { spread_px, support };
            // The wider widths by the surface, and by a random weight on it (as the
            // one-bounce layer's are by the filtered image), some of it 0.
            let lit: Vec<f64> = surface
                .iter()
                .map(|s| s * (unit() - 0.2).max(0.0))
                .collect();
            for wide in [&surface, &lit] {
                let (added, report) =
                    spread(&[rejected.as_slice()], &surface, wide, (w, h), &params);
                for ch in 0..3 {
                    let sum: f64 = added.iter().map(|a| a[ch]).sum();
                    let total: f64 = rejected.iter().map(|e| e[ch]).sum();
                    assert!((sum - total).abs() < 1e-9 * total, "{sum} against {total}");
                }
                let placed = report.restored_local + report.restored_wide;
                assert!((placed - report.rejected).abs() < 1e-9 * report.rejected);
                assert_eq!(report.lost, 0.0);
                for (p, a) in added.iter().enumerate() {
                    assert!(a.iter().all(|v| *v >= 0.0));
                    if surface[p] == 0.0 {
                        assert_eq!(*a, [0.0; 3], "background pixel {p}");
                    }
                }
            }
        }
    }

    /// A caustic that covers the surface has as much support per pixel of surface at
    /// the image's edge and beside the background as in the open, so all of it is
    /// placed at the narrowest width: at the corner (10, 0) the box of reach 4 holds 25
    /// of 81 pixels of surface, 25 of light, against 40 × 25 / 81 = 12.3 needed (40, a
    /// whole box's worth, before the scale). With the default support of 8, a lone
    /// firefly stays lone at the edge, and on an island of 3 × 3 pixels of surface,
    /// where the scale alone (8 × 9 / 81 < 1) would let it support itself.
    #[test]
    fn support_is_per_pixel_of_surface() {
        let (w, h) = (40usize, 30usize);
        let params = EnergyParams {
            spread_px: 2.0,
            support: 40.0,
        };
        let surface: Vec<f64> = (0..w * h)
            .map(|p| if p % w < 10 { 0.0 } else { 1.0 })
            .collect();
        let caustic: Vec<[f64; 3]> = surface.iter().map(|&s| [s; 3]).collect();
        let (_, report) = spread(&[caustic.as_slice()], &surface, &surface, (w, h), &params);
        assert!(
            (report.restored_local - report.rejected).abs() < 1e-9 * report.rejected,
            "{report:?}"
        );
        let island: Vec<f64> = (0..w * h)
            .map(|p| {
                let (x, y) = (p % w, p / w);
                if x.abs_diff(20) <= 1 && y.abs_diff(15) <= 1 {
                    1.0
                } else {
                    0.0
                }
            })
            .collect();
        for (firefly, surface) in [(10, &surface), (20 + 15 * w, &island)] {
            let mut rejected = vec![[0.0; 3]; w * h];
            rejected[firefly] = [5.0; 3];
            let params = EnergyParams {
                support: 8.0,
                ..params
            };
            let (_, report) = spread(&[rejected.as_slice()], surface, surface, (w, h), &params);
            assert_eq!(report.restored_local, 0.0, "firefly {firefly}: {report:?}");
        }
    }

    /// A lone firefly's light is spread wide: in the layers of direct light and one
    /// bounce only where the filtered image is lit (its right half), in the layer of
    /// longer paths over every surface pixel, the dark half too; every channel kept
    /// exactly either way. The paper's layers, 64 × 48 pixels of surface, a firefly of
    /// 50 at (20, 30) in the dark half.
    #[test]
    fn short_paths_light_goes_where_light_is() {
        let (w, h) = (64usize, 48usize);
        let mut header = CaptureHeader::with_paper_defaults(w as u32, h as u32);
        header.samples_per_pixel = SPP;
        assert_eq!(at_most_one_bounce(&header), [true, true, false]);
        let mut b = CaptureBuilder::new(header);
        let kept = ClusterStatistics::from_parts([0.1; 3], [0.2; 3], 0.09, 0.11, SPP, false);
        for p in 0..w * h {
            for layer in 0..3 {
                b.set_clusters(layer, p, &[kept.unwrap()]);
            }
            b.radiance[p] = [0.3; 3];
            b.sample_count[p] = SPP;
            b.depth[p] = 2.0;
            b.normal[p] = [0.0, 0.0, 1.0];
        }
        b.texture.iter_mut().for_each(|t| *t = [0.5; 3]);
        let capture = Capture::from_data(&b.build().unwrap()).unwrap();
        let filtered: Vec<[f32; 3]> = (0..w * h)
            .map(|p| {
                if p % w < w / 2 {
                    [0.0; 3]
                } else {
                    [1.0, 0.5, 0.25]
                }
            })
            .collect();
        for layer in 0..3 {
            let mut rejected = vec![vec![[0.0f32; 3]; w * h]; 3];
            rejected[layer][30 * w + 20] = [50.0, 40.0, 30.0];
            let mut image = filtered.clone();
            let report =
                spread_rejected(&capture, &mut image, &rejected, &EnergyParams::default()).unwrap();
            assert_eq!(report.restored_local, 0.0, "layer {layer}: {report:?}");
            let added = |p: usize, ch: usize| (image[p][ch] - filtered[p][ch]) as f64;
            for (ch, total) in [50.0, 40.0, 30.0].into_iter().enumerate() {
                let sum: f64 = (0..w * h).map(|p| added(p, ch)).sum();
                assert!((sum - total).abs() < 1e-4 * total, "layer {layer}: {sum}");
            }
            let dark: f64 = (0..w * h)
                .filter(|p| p % w < w / 2)
                .map(|p| added(p, 0))
                .sum();
            if layer < 2 {
                assert_eq!(dark, 0.0, "layer {layer}'s light on the dark half");
            } else {
                assert!(dark > 0.3 * 50.0, "layer {layer}: {dark} on the dark half");
            }
        }
    }

    /// Where no sample hit a surface the energy has nowhere to go: reported lost.
    #[test]
    fn no_surface_loses_the_energy() {
        let rejected = [[0.0; 3], [3.0; 3], [0.0; 3], [0.0; 3]];
        let none = [0.0; 4];
        let (added, report) = spread(
            &[rejected.as_slice()],
            &none,
            &none,
            (2, 2),
            &EnergyParams::default(),
        );
        assert_eq!(added, [[0.0; 3]; 4]);
        assert!((report.lost - 3.0).abs() < 1e-6, "{report:?}");
    }

    /// ⟨u, M v⟩ = ⟨M u, v⟩: the symmetry the exact scatter rests on.
    #[test]
    fn blur_is_symmetric() {
        let (w, h) = (13usize, 9usize);
        let u: Vec<[f64; 1]> = (0..w * h).map(|i| [((i * 7919) % 31) as f64]).collect();
        let v: Vec<[f64; 1]> = (0..w * h).map(|i| [((i * 104729) % 17) as f64]).collect();
        let dot =
            |a: &[[f64; 1]], b: &[[f64; 1]]| a.iter().zip(b).map(|(x, y)| x[0] * y[0]).sum::<f64>();
        for radius in [1, 3, 20] {
            let (mu, mv) = (blur(&u, (w, h), radius), blur(&v, (w, h), radius));
            assert!((dot(&u, &mv) - dot(&mu, &v)).abs() < 1e-9 * dot(&u, &mv));
        }
    }

    /// The blur against its definition: three box passes per axis, one at a time.
    #[test]
    fn blur_is_three_boxes_per_axis() {
        let (w, h) = (11usize, 7usize);
        let v: Vec<f64> = (0..w * h).map(|i| ((i * 37) % 13) as f64).collect();
        for radius in [1, 2, 9] {
            let mut slow = v.clone();
            let boxed = |img: &[f64], x: usize, y: usize, horizontal: bool| {
                let (n, at) = if horizontal { (w, x) } else { (h, y) };
                let sum: f64 = (at.saturating_sub(radius)..(at + radius + 1).min(n))
                    .map(|i| {
                        if horizontal {
                            img[y * w + i]
                        } else {
                            img[i * w + x]
                        }
                    })
                    .sum();
                sum / (2 * radius + 1) as f64
            };
            for horizontal in [true, true, true, false, false, false] {
                slow = (0..w * h)
                    .map(|p| boxed(&slow, p % w, p / w, horizontal))
                    .collect();
            }
            // Two channels at once: the second is the first doubled.
            let lanes: Vec<[f64; 2]> = v.iter().map(|&x| [x, 2.0 * x]).collect();
            let fast = blur(&lanes, (w, h), radius);
            for (a, b) in fast.iter().zip(&slow) {
                assert!((a[0] - b).abs() < 1e-12, "{a:?} against {b}");
                assert_eq!(a[1], 2.0 * a[0]);
            }
        }
    }

    /// Blocks of columns blurred side by side give every column's values to the bit as
    /// blurring it alone as one line: over several blocks and a narrower last one.
    #[test]
    fn column_blocks_blur_as_lines_do() {
        let (w, h) = (2 * COLUMN_BLOCK + 5, 23usize);
        let v: Vec<[f64; 3]> = (0..w * h)
            .map(|i| {
                let x = ((i * 7919) % 101) as f64 / 7.0;
                [x, if i % 3 == 0 { 0.0 } else { x.sqrt() }, 1.0 / (1.0 + x)]
            })
            .collect();
        for radius in [1, 4, 30] {
            let three_passes = |line: &mut Vec<[f64; 3]>| {
                let mut prefix = Vec::new();
                for _ in 0..3 {
                    let input = line.clone();
                    box_pass(&input, &mut prefix, radius, line);
                }
            };
            let mut lines = v.clone();
            for y in 0..h {
                let mut row = lines[y * w..(y + 1) * w].to_vec();
                three_passes(&mut row);
                lines[y * w..(y + 1) * w].copy_from_slice(&row);
            }
            for x in 0..w {
                let mut column: Vec<[f64; 3]> = (0..h).map(|y| lines[y * w + x]).collect();
                three_passes(&mut column);
                (0..h).for_each(|y| lines[y * w + x] = column[y]);
            }
            let bits =
                |a: &[[f64; 3]]| -> Vec<u64> { a.iter().flatten().map(|v| v.to_bits()).collect() };
            assert_eq!(
                bits(&blur(&v, (w, h), radius)),
                bits(&lines),
                "radius {radius}"
            );
        }
    }

    #[test]
    fn integral_sums_boxes() {
        let (w, h) = (7usize, 5usize);
        let v: Vec<f64> = (0..w * h).map(|i| (i % 4) as f64).collect();
        let integral = Integral::of(&v, (w, h));
        for p in 0..w * h {
            for reach in [0, 1, 3, 10] {
                let (x, y) = (p % w, p / w);
                let slow: f64 = (0..w * h)
                    .filter(|q| (q % w).abs_diff(x) <= reach && (q / w).abs_diff(y) <= reach)
                    .map(|q| v[q])
                    .sum();
                assert_eq!(integral.around(p, reach), slow);
            }
        }
    }
}
