//! Noise removal and the filters on synthetic captures with known answers, on damaged
//! inputs, and on rendered scenes against a high-spp render.

use piaf_filter::{FilterParams, Method, Mixing, filter, poisson_filter_layer};
use piaf_format::{Capture, CaptureBuilder, CaptureHeader, ClusterStatistics, random_capture};
use piaf_rejection::{RejectionParams, reject};
use piaf_tracer::clusters::{ClusterParams, add_sample, merge_to};
use piaf_tracer::sampler::SampleStream;

/// Clusters of one pixel layer built from (R, I) samples exactly as the tracer does.
fn cluster(samples: &[([f32; 3], [f32; 3])]) -> Vec<ClusterStatistics> {
    let p = ClusterParams::paper();
    let mut items = vec![ClusterStatistics::default(); p.capacity()];
    let mut len = 0;
    for (i, (r, irr)) in samples.iter().enumerate() {
        add_sample(&mut items, &mut len, *r, *irr, p.mu);
        if (i + 1) % p.batch == 0 || i + 1 == samples.len() {
            merge_to(&mut items, &mut len, p.max_clusters, p.phi, p.gradient);
        }
    }
    items.truncate(len);
    items
}

/// A one-layer capture of a flat diffuse plane: texture `t(x, y)`, per-sample
/// irradiance `irr(x, y, rng)` (grey), R = I · T / π per sample.
fn plane(
    w: u32,
    h: u32,
    spp: u32,
    t: impl Fn(u32, u32) -> f32,
    irr: impl Fn(u32, u32, &mut SampleStream) -> f32,
) -> Capture {
    coloured_plane(w, h, spp, t, |x, y, rng| [irr(x, y, rng); 3])
}

/// [`plane`] with a per-sample irradiance of any colour.
fn coloured_plane(
    w: u32,
    h: u32,
    spp: u32,
    t: impl Fn(u32, u32) -> f32,
    irr: impl Fn(u32, u32, &mut SampleStream) -> [f32; 3],
) -> Capture {
    let mut header = CaptureHeader::with_paper_defaults(w, h);
    header.layers.truncate(1);
    header.samples_per_pixel = spp;
    let mut b = CaptureBuilder::new(header);
    for y in 0..h {
        for x in 0..w {
            let p = (y * w + x) as usize;
            let texture = t(x, y);
            let mut rng = SampleStream::new(1, p as u64, 0);
            let samples: Vec<_> = (0..spp)
                .map(|_| {
                    let i = irr(x, y, &mut rng);
                    (i.map(|i| i * texture / std::f32::consts::PI), i)
                })
                .collect();
            let mut radiance = [0.0f32; 3];
            for (r, _) in &samples {
                for ch in 0..3 {
                    radiance[ch] += r[ch] / spp as f32;
                }
            }
            b.set_clusters(0, p, &cluster(&samples));
            b.texture[p] = [texture; 3];
            b.radiance[p] = radiance;
            b.sample_count[p] = spp;
            b.depth[p] = 1.0;
            b.normal[p] = [0.0, 0.0, 1.0];
        }
    }
    Capture::from_data(&b.build().unwrap()).unwrap()
}

fn lum(c: [f32; 3]) -> f32 {
    piaf_format::luminance(c)
}

#[test]
fn a_1x1_window_without_rejection_reproduces_the_path_traced_image() {
    let data = random_capture(12, 9, 3, 8, 16, 4);
    let mut c = Capture::from_data(&data).unwrap();
    piaf_rejection::clear(&mut c).unwrap();
    // Every mixture of the bands: the consistent one, the paper's, p's own (τ = 0),
    // and between; and the consistent one on fixed bins.
    let mixings = [
        Mixing::Consistent,
        Mixing::Paper,
        Mixing::Prior(0.0),
        Mixing::Prior(8.0),
        Mixing::Binned,
    ];
    for mixing in mixings {
        let params = FilterParams {
            mixing,
            ..FilterParams::with_window(1)
        };
        one_by_one_window_is_path_traced(&c, &params);
    }
}

fn one_by_one_window_is_path_traced(c: &Capture, params: &FilterParams) {
    let (c, params) = (c, *params);
    let image = filter(c, Method::Poisson, &params).unwrap();
    for (p, (got, want)) in image.iter().zip(c.radiance()).enumerate() {
        for ch in 0..3 {
            assert!(
                (got[ch] - want[ch]).abs() <= 1e-5 * want[ch].abs().max(1.0),
                "pixel {p}: {got:?} vs {want:?}"
            );
        }
    }
    for layer in 0..3 {
        let filtered = poisson_filter_layer(c, layer, &params).unwrap();
        for (p, got) in filtered.iter().enumerate() {
            let spp = c.sample_count()[p] as f32;
            let mut want = [0.0f32; 3];
            for cl in c.clusters_of(layer, p) {
                for (w, r) in want.iter_mut().zip(cl.radiance) {
                    *w += r / spp;
                }
            }
            for ch in 0..3 {
                assert!(
                    (got[ch] - want[ch]).abs() <= 1e-5 * want[ch].abs().max(1.0),
                    "layer {layer} pixel {p}"
                );
            }
        }
    }
}

#[test]
fn constant_irradiance_comes_back_constant() {
    let c = plane(24, 24, 8, |_, _| 0.7, |_, _, _| 2.0);
    let want = 2.0 * 0.7 / std::f32::consts::PI;
    let binned = FilterParams {
        mixing: Mixing::Binned,
        ..FilterParams::paper()
    };
    for (method, params) in [
        (Method::Poisson, FilterParams::paper()),
        (Method::Poisson, binned),
        (Method::CrossBilateral, FilterParams::paper()),
        (Method::None, FilterParams::paper()),
    ] {
        for v in filter(&c, method, &params).unwrap() {
            assert!(
                (lum(v) - want).abs() < 1e-5,
                "{method:?} {:?}: {v:?} vs {want}",
                params.mixing
            );
        }
    }
}

/// Mean luminance over the pixels of `img` (width `w`) with x and y in `range`.
fn mean_over(img: &[[f32; 3]], w: usize, range: std::ops::Range<usize>) -> f32 {
    let pixels: Vec<f32> = range
        .clone()
        .flat_map(|y| range.clone().map(move |x| y * w + x))
        .map(|p| lum(img[p]))
        .collect();
    pixels.iter().sum::<f32>() / pixels.len() as f32
}

/// Every pixel draws from one mixture: 10 % of the samples at 10 × the irradiance of the
/// rest. The consistent mixing keeps the rare bright band's share (measured −0.04 %);
/// the paper's weighs each band by how well its counts agree across the window, and the
/// rare band's agree less (measured −14 %, analytic limit −15 %; docs/filter.md).
#[test]
fn a_rare_bright_band_keeps_its_share_at_256_spp() {
    let irr = |_, _, rng: &mut SampleStream| if rng.uniform() < 0.1 { 10.0 } else { 1.0 };
    let c = plane(40, 40, 256, |_, _| 0.5, irr);
    let want = 1.9 * 0.5 / std::f32::consts::PI;
    let error = |mixing| {
        let params = FilterParams {
            mixing,
            ..FilterParams::paper()
        };
        let image = filter(&c, Method::Poisson, &params).unwrap();
        mean_over(&image, 40, 10..30) / want - 1.0
    };
    let (consistent, paper) = (error(Mixing::Consistent), error(Mixing::Paper));
    let binned = error(Mixing::Binned);
    eprintln!(
        "relative error of the mean: consistent {consistent:+.4}, binned {binned:+.4}, paper {paper:+.4}"
    );
    assert!(
        consistent.abs() < 0.01,
        "consistent mixing: {consistent:+.4}"
    );
    assert!(binned.abs() < 0.01, "binned mixing: {binned:+.4}");
    assert!(
        paper < -0.05,
        "the paper's mixing was measured 10 % low: {paper:+.4}"
    );
}

/// The same light at every pixel, its samples spread over four octaves (log-uniform):
/// at 256 spp each pixel's clusters split them differently, a few wide clusters here,
/// more narrow ones there. The binned mixing must still see the pixels as alike and
/// average over its window; with each cluster put at its mean alone, the histograms of
/// such neighbours differed by more the more samples they held, and the filter left the
/// image nearly as noisy as path tracing.
#[test]
fn the_binned_mixing_averages_light_its_pixels_cluster_differently() {
    let irr = |_, _, rng: &mut SampleStream| 0.25 * 16f32.powf(rng.uniform());
    binned_spreads_light_below(0.35, irr);
}

/// Half of every pixel's samples are lit (at 1000), half are nearly black, at a
/// luminance of each pixel's own between 10⁻⁶ and 0.1, all in the bottom bin. The dim
/// samples carry at most 10⁻⁴ of the light, so their differences must not keep the
/// neighbours' lit samples out: the binned mixing's mean test forgives a bin that
/// carries little of p's light. 256 spp; the filtered image's relative spread is 0.27 ×
/// path tracing's, and 0.43 × with the mean test alone, where a neighbour whose dim
/// light is several times p's has a χ² in the thousands.
#[test]
fn the_binned_mixing_is_not_stopped_by_light_too_dim_to_matter() {
    let irr = |x: u32, y: u32, rng: &mut SampleStream| {
        if rng.uniform() < 0.5 {
            1000.0
        } else {
            // A pixel's own, from a hash of its position.
            let h = (x.wrapping_mul(73_856_093) ^ y.wrapping_mul(19_349_663)) % 1000;
            1e-6 * 10f32.powf(5.0 * h as f32 / 1000.0)
        }
    };
    binned_spreads_light_below(0.35, irr);
}

/// A 32 × 32 plane of texture 0.5 at 256 spp with irradiance `irr`, filtered with the
/// binned mixing: the relative spread (standard deviation over mean) of the luminance
/// of its 16 × 16 middle pixels must be below `share` of the path-traced image's.
fn binned_spreads_light_below(share: f32, irr: impl Fn(u32, u32, &mut SampleStream) -> f32) {
    let c = plane(32, 32, 256, |_, _| 0.5, irr);
    let params = FilterParams {
        mixing: Mixing::Binned,
        ..FilterParams::paper()
    };
    let image = filter(&c, Method::Poisson, &params).unwrap();
    let spread = |img: &[[f32; 3]]| {
        let inner: Vec<f32> = (8..24)
            .flat_map(|y| (8..24).map(move |x| y * 32 + x))
            .map(|p| lum(img[p]))
            .collect();
        let mean = inner.iter().sum::<f32>() / inner.len() as f32;
        let var = inner.iter().map(|v| (v - mean).powi(2)).sum::<f32>() / inner.len() as f32;
        var.sqrt() / mean
    };
    let (filtered, traced) = (spread(&image), spread(c.radiance()));
    eprintln!("relative spread: binned {filtered:.4}, path tracing {traced:.4}");
    assert!(
        filtered < share * traced,
        "binned {filtered:.4} against path tracing {traced:.4}"
    );
}

/// Two lights of one luminance and different colours: left of x = 16 each sample is lit
/// by the red one or the blue one (a coin toss, as a path tracer picks one of several
/// lights), right of it by the blue one alone. The luminance bins cannot tell the halves
/// apart, so every window pixel weighs alike, and a bin's colour taken from the whole
/// window mixed the other half's into every pixel within five of the edge (`bars`'
/// coloured shadows). Two to four pixels from the edge, where the ring of eight about a
/// pixel lies on its side, the red share of the filtered light must be within 4.5 % of
/// the two lights' difference of the truth at 256 spp (measured: at most 3.1 %; with the
/// bins' colour from the window's alone, 8.4 % and 7.0 % at the two columns nearest
/// the edge); and at 16 spp, far from the edge, the filter must still remove most of
/// the coin tosses' colour noise.
#[test]
fn a_colour_edge_the_luminance_cannot_see_stays_in_place() {
    let red = [2.0, 0.5, 0.5];
    let blue_b = (lum(red) - lum([0.5, 0.5, 0.0])) / lum([0.0, 0.0, 1.0]);
    let blue = [0.5, 0.5, blue_b];
    let irr = move |x: u32, _, rng: &mut SampleStream| {
        let light = if x < 16 && rng.uniform() < 0.5 {
            red
        } else {
            blue
        };
        let intensity = 0.5 + rng.uniform();
        light.map(|c| c * intensity)
    };
    let red_share = |v: [f32; 3]| v[0] / lum(v);
    let want = |x: u32| {
        if x < 16 {
            red_share([0, 1, 2].map(|ch| 0.5 * (red[ch] + blue[ch])))
        } else {
            red_share(blue)
        }
    };
    let scale = red_share(red) - red_share(blue);
    let c = coloured_plane(32, 16, 256, |_, _| 0.8, irr);
    let image = filter(&c, Method::Poisson, &FilterParams::paper()).unwrap();
    let errors = [12, 13, 14, 17, 18, 19].map(|x| {
        let error = (4..12)
            .map(|y| red_share(image[(y * 32 + x) as usize]) - want(x))
            .sum::<f32>()
            / 8.0;
        (x, error / scale)
    });
    eprintln!("red share off by (column, share of the lights' difference): {errors:.4?}");
    for (x, error) in errors {
        assert!(
            error.abs() < 0.045,
            "x = {x}: the red share is off by {error:.3} of the lights' difference"
        );
    }
    let c = coloured_plane(32, 16, 16, |_, _| 0.8, irr);
    let image = filter(&c, Method::Poisson, &FilterParams::paper()).unwrap();
    let spread = |img: &[[f32; 3]]| {
        let shares: Vec<f32> = (4..12)
            .flat_map(|y| (2..10).map(move |x| red_share(img[y * 32 + x])))
            .collect();
        let mean = shares.iter().sum::<f32>() / shares.len() as f32;
        (shares.iter().map(|v| (v - mean).powi(2)).sum::<f32>() / shares.len() as f32).sqrt()
    };
    let (filtered, traced) = (spread(&image), spread(c.radiance()));
    eprintln!("spread of the red share at 16 spp: filtered {filtered:.4}, path traced {traced:.4}");
    assert!(
        filtered < 0.35 * traced,
        "filtered {filtered:.4} against path tracing {traced:.4}"
    );
}

/// `bars`' pixel (206, 149), 256 spp, in the layer of direct light, by its clusters: in a
/// line two pixels wide the samples of two lights (luminance 1.0 and 1.8) made one
/// cluster, which the bins spread up to 2.5, and the third light (3.3) is in shadow; the
/// pixels on either side have a cluster per light. Their counts differ from the line's
/// in the third light's bin by some 40 samples, which the sum over the bins, taken over
/// its degrees of freedom, weighed at a few hundredths each, and a window holds a hundred
/// such: the line took the third light's light into its shadow (+3.9 % on its path-traced
/// value). One bin's difference now counts on its own in that layer: the line must stay
/// within 2 % of its own path-traced value (measured: +0.00 %), and the lit sides within
/// 1 % of theirs.
#[test]
fn one_bins_difference_keeps_a_thin_shadow_of_one_light_dark() {
    let (w, h) = (32u32, 16u32);
    let in_line = |x: u32| x == 15 || x == 16;
    let cluster = |n: u32, mean: f32, min: f32, max: f32| {
        let i = [mean * n as f32; 3];
        let r = i.map(|v| v * 0.8 / std::f32::consts::PI);
        ClusterStatistics::from_parts(r, i, min, max, n, false).unwrap()
    };
    let black =
        |n: u32| ClusterStatistics::from_parts([0.0; 3], [0.0; 3], 0.0, 0.0, n, false).unwrap();
    let line = [
        black(163),
        cluster(3, 0.12, 0.117, 0.132),
        cluster(90, 1.486, 0.756, 3.31),
    ];
    let side = [
        black(123),
        cluster(3, 0.11, 0.074, 0.146),
        cluster(48, 0.974, 0.656, 1.249),
        cluster(35, 1.727, 1.623, 1.858),
        cluster(47, 3.324, 3.282, 3.36),
    ];
    let mut header = CaptureHeader::with_paper_defaults(w, h);
    header.layers.truncate(1);
    header.samples_per_pixel = 256;
    let mut b = CaptureBuilder::new(header);
    for y in 0..h {
        for x in 0..w {
            let p = (y * w + x) as usize;
            let clusters: &[ClusterStatistics] = if in_line(x) { &line } else { &side };
            b.set_clusters(0, p, clusters);
            b.texture[p] = [0.8; 3];
            b.radiance[p] =
                [0, 1, 2].map(|ch| clusters.iter().map(|c| c.radiance[ch]).sum::<f32>() / 256.0);
            b.sample_count[p] = 256;
            b.depth[p] = 1.0;
            b.normal[p] = [0.0, 0.0, 1.0];
        }
    }
    let c = Capture::from_data(&b.build().unwrap()).unwrap();
    let image = filter(&c, Method::Poisson, &FilterParams::paper()).unwrap();
    let error = |x: u32| {
        let p = (8 * w + x) as usize;
        lum(image[p]) / lum(c.radiance()[p]) - 1.0
    };
    let (line, lit) = ((error(15) + error(16)) / 2.0, (error(10) + error(21)) / 2.0);
    eprintln!("the line's light off by {line:+.4}, the lit sides' by {lit:+.4}");
    assert!(line.abs() < 0.02, "the thin shadow: {line:+.4}");
    assert!(lit.abs() < 0.01, "the lit sides: {lit:+.4}");
}

/// A penumbra: the share of lit samples ramps from 0 to 1 across 64 pixels, so every
/// window holds several proportions. The consistent mixing's error falls as the sample
/// count grows (the paper's rises: each band's effective window shrinks with n).
#[test]
fn a_penumbra_converges_as_the_sample_count_grows() {
    let (w, h) = (64u32, 24u32);
    let lit_share = move |x: u32| (x as f32 + 0.5) / w as f32;
    let want = |x: u32| lit_share(x) * 0.6 / std::f32::consts::PI;
    let rms_error = |spp: u32, mixing: Mixing| {
        let irr = move |x, _, rng: &mut SampleStream| {
            if rng.uniform() < lit_share(x) {
                1.0
            } else {
                0.0
            }
        };
        let c = plane(w, h, spp, |_, _| 0.6, irr);
        let params = FilterParams {
            mixing,
            ..FilterParams::paper()
        };
        let image = filter(&c, Method::Poisson, &params).unwrap();
        let mut sum = 0.0;
        let mut n = 0;
        for y in 6..h - 6 {
            for x in 6..w - 6 {
                let d = lum(image[(y * w + x) as usize]) - want(x);
                sum += d * d;
                n += 1;
            }
        }
        (sum / n as f32).sqrt()
    };
    for mixing in [Mixing::Consistent, Mixing::Binned] {
        let errors = [16, 64, 256].map(|spp| rms_error(spp, mixing));
        eprintln!("{mixing:?}: penumbra RMS error at 16, 64, 256 spp: {errors:?}");
        assert!(
            errors[1] < errors[0] && errors[2] < errors[1],
            "{mixing:?}: the error must fall with the sample count: {errors:?}"
        );
    }
}

/// Lit (noisy irradiance around 1) left of x = 16, in shadow (0) right of it.
fn hard_shadow_edge() -> Capture {
    plane(
        32,
        16,
        16,
        |_, _| 0.8,
        |x, _, rng| if x < 16 { 0.5 + rng.uniform() } else { 0.0 },
    )
}

#[test]
fn a_hard_shadow_edge_stays_sharp_under_the_poisson_filter_and_blurs_under_cross_bilateral() {
    let c = hard_shadow_edge();
    let lit = 0.8 / std::f32::consts::PI;
    let poisson = filter(&c, Method::Poisson, &FilterParams::paper()).unwrap();
    let cross = filter(&c, Method::CrossBilateral, &FilterParams::paper()).unwrap();
    let binned = FilterParams {
        mixing: Mixing::Binned,
        ..FilterParams::paper()
    };
    let binned = filter(&c, Method::Poisson, &binned).unwrap();
    for y in 0..16 {
        let (first_dark, last_lit) = (y * 32 + 16, y * 32 + 15);
        assert!(
            lum(binned[first_dark]) < 0.01 * lit && lum(binned[last_lit]) > 0.9 * lit,
            "the binned mixing blurs the edge: {:?} {:?}",
            binned[last_lit],
            binned[first_dark]
        );
    }
    for y in 0..16 {
        let first_dark = y * 32 + 16;
        let last_lit = first_dark - 1;
        assert!(
            lum(poisson[first_dark]) < 0.01 * lit,
            "Poisson leaks light into the shadow: {:?}",
            poisson[first_dark]
        );
        assert!(
            lum(poisson[last_lit]) > 0.9 * lit,
            "Poisson darkens the lit side: {:?}",
            poisson[last_lit]
        );
        assert!(
            lum(cross[first_dark]) > 0.05 * lit,
            "cross-bilateral expected to blur the edge: {:?}",
            cross[first_dark]
        );
    }
    // And the Poisson filter still removes noise on the lit side.
    let noise = |img: &[[f32; 3]]| -> f32 {
        let v: Vec<f32> = (0..16)
            .flat_map(|y| (2..12).map(move |x| y * 32 + x))
            .map(|p| lum(img[p]))
            .collect();
        let m = v.iter().sum::<f32>() / v.len() as f32;
        (v.iter().map(|x| (x - m) * (x - m)).sum::<f32>() / v.len() as f32).sqrt()
    };
    let raw = filter(&c, Method::None, &FilterParams::paper()).unwrap();
    assert!(
        noise(&poisson) < 0.5 * noise(&raw),
        "{} vs {}",
        noise(&poisson),
        noise(&raw)
    );
}

#[test]
fn thin_dark_lines_survive_a_21x21_window() {
    // Mortar: every 12th column has texture 0.05, the bricks 0.8, so a window holds one
    // line (with a line every 8 columns the cross-bilateral filter borrows from the
    // neighbouring lines and the gap closes to 3×: measured 4.6e-6 against 1.5e-5).
    // Smooth light: every sample's irradiance lies within ±25 % of 1.
    let t = |x: u32, _| if x.is_multiple_of(12) { 0.05 } else { 0.8 };
    let c = plane(48, 48, 16, t, |_, _, rng| 0.75 + 0.5 * rng.uniform());
    let params = FilterParams::with_window(21);
    let truth = |x: u32| 1.0 * t(x, 0) / std::f32::consts::PI; // E[I] = 1
    let line_error = |img: &[[f32; 3]]| -> f32 {
        let mut e = 0.0;
        let mut n = 0.0;
        // Lines away from the image border, where every window is whole.
        for y in 11..37 {
            for x in (11..37u32).filter(|x| x.is_multiple_of(12)) {
                let d = lum(img[(y * 48 + x) as usize]) - truth(x);
                e += d * d / (truth(x) * truth(x));
                n += 1.0;
            }
        }
        e / n
    };
    let poisson = line_error(&filter(&c, Method::Poisson, &params).unwrap());
    let cross = line_error(&filter(&c, Method::CrossBilateral, &params).unwrap());
    let raw = line_error(&filter(&c, Method::None, &params).unwrap());
    let paper = FilterParams {
        mixing: Mixing::Paper,
        ..params
    };
    let paper = line_error(&filter(&c, Method::Poisson, &paper).unwrap());
    eprintln!(
        "relative MSE on the lines: Poisson {poisson}, paper's mixing {paper}, cross-bilateral {cross}, raw {raw}"
    );
    assert!(poisson < 2e-5, "relative MSE on the lines {poisson}");
    assert!(
        poisson < 0.2 * cross,
        "Poisson {poisson} vs cross-bilateral {cross} (raw {raw})"
    );
}

#[test]
fn no_nan_inf_or_negative_for_any_capture_or_window() {
    let mut captures = vec![
        plane(9, 7, 1, |_, _| 0.0, |_, _, rng| rng.uniform()), // black texture
        plane(9, 7, 1, |_, _| 0.5, |_, _, _| 0.0),             // zero irradiance
        plane(
            9,
            7,
            1,
            |x, _| x as f32 * 0.1,
            |_, _, rng| rng.uniform() * 100.0,
        ), // 1 spp
    ];
    for seed in 0..4 {
        captures.push(
            Capture::from_data(&random_capture(10, 6, 3, 8, 1 + seed as u32 * 5, seed)).unwrap(),
        );
    }
    for mut c in captures {
        for window in [1, 3, 11, 63] {
            reject(
                &mut c,
                &RejectionParams {
                    window_px: window.min(63),
                    ..RejectionParams::paper()
                },
            )
            .unwrap();
            let binned = FilterParams {
                mixing: Mixing::Binned,
                ..FilterParams::with_window(window)
            };
            for (method, params) in [
                (Method::Poisson, FilterParams::with_window(window)),
                (Method::Poisson, binned),
                (Method::CrossBilateral, FilterParams::with_window(window)),
                (Method::None, FilterParams::with_window(window)),
            ] {
                for v in filter(&c, method, &params).unwrap() {
                    assert!(
                        v.iter().all(|x| x.is_finite() && *x >= 0.0),
                        "{method:?} {:?} σ={window}: {v:?}",
                        params.mixing
                    );
                }
            }
        }
    }
}

#[test]
fn a_firefly_is_flagged_and_a_caustic_is_kept() {
    // A 16×16 dark plane; one sample of one pixel is 1000× brighter (a firefly); a
    // 3×3 patch elsewhere has two bright samples per pixel (a caustic).
    let c = plane(
        16,
        16,
        8,
        |_, _| 0.5,
        |x, y, rng| {
            let s = rng.uniform();
            if (x, y) == (3, 3) && s < 0.15 {
                1000.0
            } else if (10..13).contains(&x) && (10..13).contains(&y) && s < 0.3 {
                400.0 * (1.0 + 0.1 * s)
            } else {
                0.1 + 0.01 * s
            }
        },
    );
    let mut c = c;
    let report = reject(&mut c, &RejectionParams::paper()).unwrap();
    let bright = |c: &Capture, p: usize| {
        c.clusters_of(0, p)
            .iter()
            .filter(|k| k.max > 100.0)
            .map(|k| k.is_outlier())
            .collect::<Vec<_>>()
    };
    assert!(
        bright(&c, 3 * 16 + 3).iter().all(|&o| o),
        "the firefly is flagged"
    );
    for y in 10..13 {
        for x in 10..13 {
            assert!(
                bright(&c, y * 16 + x).iter().all(|&o| !o),
                "the caustic at ({x}, {y}) is kept"
            );
        }
    }
    assert!(report.n_outlier_samples >= 1 && report.sample_share() < 0.01);
}

/// The bundled `bars` and `spheres` at 16 spp against a 1024-spp render of another seed
/// (128 × 128 to keep the suite fast). Asserted: the Poisson filter beats the unfiltered
/// image and the cross-bilateral filter on both (measured on `bars`: 0.0204 against
/// 0.0248 with the default, binned mixing; the consistent mixing, 0.0280 when
/// measured, and the paper's, 0.0296, did not beat it).
#[test]
fn poisson_filter_on_rendered_bars_and_spheres_at_16_spp() {
    use piaf_tracer::{RenderControl, RenderSettings, Scene, render};
    for name in ["spheres", "bars"] {
        let scene = Scene::from_scene_file(
            &crate::support::repo_root()
                .join("scenes")
                .join(name)
                .join("scene.toml"),
        )
        .unwrap();
        let mut s = RenderSettings::defaults_for(&scene);
        (s.width, s.height, s.spp, s.seed) = (128, 128, 16, 1);
        let noisy = render(&scene, &s, &RenderControl::default()).unwrap();
        (s.spp, s.seed, s.clusters) = (1024, 2, None);
        let reference = render(&scene, &s, &RenderControl::default()).unwrap().image;
        let mut c = Capture::from_parts(&noisy.capture.as_ref().unwrap().parts()).unwrap();
        reject(&mut c, &RejectionParams::paper()).unwrap();
        let err = |m: Method| {
            piaf_metrics::rel_mse(
                &filter(&c, m, &FilterParams::paper()).unwrap(),
                &reference,
                0.01,
            )
        };
        let (poisson, cross, none) = (
            err(Method::Poisson),
            err(Method::CrossBilateral),
            err(Method::None),
        );
        eprintln!(
            "{name}: relMSE Poisson {poisson:.5}, cross-bilateral {cross:.5}, unfiltered {none:.5}"
        );
        assert!(
            poisson < none,
            "{name}: Poisson {poisson} vs unfiltered {none}"
        );
        assert!(
            poisson < cross,
            "{name}: Poisson {poisson} vs cross-bilateral {cross}"
        );
    }
}

/// The default filter on the bundled `cornell` (48 × 48) against a 4096-spp render of
/// another seed: its error falls from 16 to 64 to 256 spp, and stays below path
/// tracing's at each (the paper's mixing rose past 16–32 spp: docs/filter.md).
#[test]
fn the_default_filter_converges_on_cornell() {
    use piaf_tracer::{RenderControl, RenderSettings, Scene, render};
    let scene = Scene::from_scene_file(
        &crate::support::repo_root()
            .join("scenes")
            .join("cornell")
            .join("scene.toml"),
    )
    .unwrap();
    let mut s = RenderSettings::defaults_for(&scene);
    (s.width, s.height, s.spp, s.seed, s.clusters) = (48, 48, 4096, 2, None);
    let reference = render(&scene, &s, &RenderControl::default()).unwrap().image;
    s.clusters = RenderSettings::defaults_for(&scene).clusters;
    let errors = [16, 64, 256].map(|spp| {
        (s.spp, s.seed) = (spp, 1);
        let noisy = render(&scene, &s, &RenderControl::default()).unwrap();
        let mut c = Capture::from_parts(&noisy.capture.as_ref().unwrap().parts()).unwrap();
        reject(&mut c, &RejectionParams::paper()).unwrap();
        let filtered = filter(&c, Method::Poisson, &FilterParams::paper()).unwrap();
        let err = |image: &[[f32; 3]]| piaf_metrics::rel_mse(image, &reference, 0.01);
        (err(&filtered), err(&noisy.image))
    });
    eprintln!("cornell 48², relMSE (filtered, path traced) at 16, 64, 256 spp: {errors:?}");
    assert!(
        errors[1].0 < errors[0].0 && errors[2].0 < errors[1].0,
        "the error must fall with the sample count: {errors:?}"
    );
    for (filtered, path_traced) in errors {
        assert!(filtered < path_traced, "{errors:?}");
    }
}

#[test]
fn filtering_never_modifies_the_capture_file() {
    let dir = crate::support::temp_dir();
    let path = dir.path().join("c.capture");
    random_capture(16, 16, 3, 8, 8, 11)
        .write_atomic(&path)
        .unwrap();
    let before = std::fs::read(&path).unwrap();
    let out = dir.path().join("f.exr");
    for args in [
        vec![
            "filter",
            path.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ],
        vec![
            "filter",
            path.to_str().unwrap(),
            "--no-rejection",
            "--method",
            "cross-bilateral",
            "--out",
            out.to_str().unwrap(),
        ],
    ] {
        let o = crate::support::piaf(&args);
        assert!(o.status.success(), "{}", crate::support::stderr(&o));
    }
    let sweep = dir.path().join("sweep");
    let o = crate::support::piaf(&[
        "sweep",
        path.to_str().unwrap(),
        "--density",
        "1,4",
        "--sigma",
        "3,5",
        "--out",
        sweep.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", crate::support::stderr(&o));
    assert_eq!(
        std::fs::read(&path).unwrap(),
        before,
        "the capture's bytes are unchanged"
    );
    for f in [
        "d1-s3.exr",
        "d4-s5.exr",
        "contact-sheet.png",
        "sweep.md",
        "sweep.csv",
    ] {
        assert!(sweep.join(f).exists(), "{f}");
    }
}

/// `piaf filter --rows` on three bands of a rendered scene, `piaf stitch`ed in another
/// order, gives the image `piaf filter` gives, bit for bit (with noise removal and the
/// energy step, which the stitch runs); a band of another capture is refused.
#[test]
fn filter_rows_and_stitch_give_the_whole_filter_bit_for_bit() {
    use piaf_tracer::{RenderControl, RenderSettings, Scene, render};
    let dir = crate::support::temp_dir();
    let scene = Scene::from_scene_file(
        &crate::support::repo_root()
            .join("scenes")
            .join("spheres")
            .join("scene.toml"),
    )
    .unwrap();
    let mut s = RenderSettings::defaults_for(&scene);
    (s.width, s.height, s.spp, s.seed) = (40, 37, 4, 1);
    let path = dir.path().join("c.capture");
    let capture = render(&scene, &s, &RenderControl::default()).unwrap();
    capture
        .capture
        .as_ref()
        .unwrap()
        .write_atomic(&path)
        .unwrap();
    let p = |name: &str| dir.path().join(name).to_str().unwrap().to_string();
    let run = |args: &[&str]| {
        let o = crate::support::piaf(args);
        assert!(
            o.status.success(),
            "{args:?}: {}",
            crate::support::stderr(&o)
        );
    };
    let capture_path = path.to_str().unwrap();
    run(&["filter", capture_path, "--out", &p("whole.exr")]);
    for (rows, name) in [("0..13", "a.exr"), ("13..14", "b.exr"), ("14..37", "c.exr")] {
        run(&["filter", capture_path, "--rows", rows, "--out", &p(name)]);
    }
    run(&[
        "stitch",
        capture_path,
        &p("c.exr"),
        &p("a.exr"),
        &p("b.exr"),
        "--out",
        &p("stitched.exr"),
    ]);
    let (_, _, whole) = piaf_metrics::read_exr(std::path::Path::new(&p("whole.exr"))).unwrap();
    let (w, h, stitched) =
        piaf_metrics::read_exr(std::path::Path::new(&p("stitched.exr"))).unwrap();
    assert_eq!((w, h), (40, 37));
    let bits = |v: &[[f32; 3]]| v.iter().flatten().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert!(
        bits(&stitched) == bits(&whole),
        "the stitched image differs"
    );
    // Given the bin scales `piaf inspect` prints, a band is the same band, to the byte.
    let o = crate::support::piaf(&["inspect", capture_path, "--json"]);
    assert!(o.status.success(), "{}", crate::support::stderr(&o));
    let inspection: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let scales: Vec<String> = inspection["bin_scales"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap().to_string())
        .collect();
    assert_eq!(scales.len(), 3, "one per layer");
    let scales = scales.join(",");
    let band_given = |scales: &str, name: &str| {
        run(&[
            "filter",
            capture_path,
            "--rows",
            "13..14",
            "--bin-scales",
            scales,
            "--out",
            &p(name),
        ])
    };
    band_given(&scales, "b-given.exr");
    assert_eq!(
        std::fs::read(p("b-given.exr")).unwrap(),
        std::fs::read(p("b.exr")).unwrap(),
        "a band given the capture's bin scales"
    );
    // And the scales are used: two octaves higher, the band's image is another.
    let higher: Vec<String> = scales
        .split(',')
        .map(|b| (b.parse::<f32>().unwrap() + 2.0).to_string())
        .collect();
    band_given(&higher.join(","), "b-higher.exr");
    let band = |name: &str| piaf_metrics::read_exr_band(std::path::Path::new(&p(name))).unwrap();
    assert!(
        bits(&band("b-higher.exr").rgb) != bits(&band("b.exr").rgb),
        "bins two octaves higher change nothing"
    );
    // Scales of another layer count, or given to another mixing, are refused.
    for (extra, says) in [
        (vec!["--bin-scales", "-3,-4"], "bin scales for 2 layers"),
        (
            vec!["--bin-scales", &scales, "--mixing", "consistent"],
            "--bin-scales places the binned mixing's bins",
        ),
    ] {
        let mut args = vec!["filter", capture_path, "--rows", "0..13", "--out"];
        let out = p("refused.exr");
        args.push(&out);
        args.extend(extra);
        let o = crate::support::piaf(&args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: a usage error");
        assert!(
            crate::support::stderr(&o).contains(says),
            "{}",
            crate::support::stderr(&o)
        );
        assert!(!dir.path().join("refused.exr").exists());
    }
    // The energy step ran: without it the image is another one.
    run(&[
        "filter",
        capture_path,
        "--no-energy-keep",
        "--out",
        &p("dropped.exr"),
    ]);
    let (_, _, dropped) = piaf_metrics::read_exr(std::path::Path::new(&p("dropped.exr"))).unwrap();
    assert!(
        bits(&dropped) != bits(&whole),
        "no energy was spread in this test"
    );
    // A band of another capture (another seed) is refused, and nothing is written.
    s.seed = 2;
    let other = dir.path().join("other.capture");
    render(&scene, &s, &RenderControl::default())
        .unwrap()
        .capture
        .unwrap()
        .write_atomic(&other)
        .unwrap();
    run(&[
        "filter",
        other.to_str().unwrap(),
        "--rows",
        "13..14",
        "--out",
        &p("other-b.exr"),
    ]);
    let o = crate::support::piaf(&[
        "stitch",
        capture_path,
        &p("a.exr"),
        &p("other-b.exr"),
        &p("c.exr"),
        "--out",
        &p("mixed.exr"),
    ]);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        crate::support::stderr(&o).contains("is not a band of"),
        "{}",
        crate::support::stderr(&o)
    );
    assert!(!dir.path().join("mixed.exr").exists());
}

/// A glossy highlight next to a pixel that saw none in that layer (`spheres`, 256², 16
/// spp: the largest errors were such pixels, lit by a neighbour's one-bounce highlight
/// of f̂_s ≈ 100 that their own 16 samples missed). p's own samples of every layer say
/// its BSDF is dim (f̂_s = 1/π on a diffuse first layer), so the neighbour's highlight,
/// which lies in a gap of p's, is weighed with that f̂_s, not with its own: p stays
/// near its path-traced value. Before (gap f̂_s unbounded where the layer held no lit
/// sample of p) p took 5 × its own value.
#[test]
fn a_neighbours_glossy_highlight_does_not_light_a_pixel_that_missed_it() {
    let (w, h, spp) = (5u32, 5u32, 16u32);
    let mut header = CaptureHeader::with_paper_defaults(w, h);
    header.layers.truncate(2);
    header.samples_per_pixel = spp;
    let mut b = CaptureBuilder::new(header);
    let glossy = (2usize, 2usize); // the pixel whose second layer saw the highlight
    for y in 0..h as usize {
        for x in 0..w as usize {
            let p = y * w as usize + x;
            // Layer 0: diffuse, lit, R = I · T / π.
            let direct: Vec<_> = (0..spp)
                .map(|i| {
                    let irr = 1.0 + 0.01 * i as f32;
                    ([irr / std::f32::consts::PI; 3], [irr; 3])
                })
                .collect();
            // Layer 1: black, but for two samples of a highlight (f̂_s ≈ 150) at `glossy`.
            let mut bounce: Vec<_> = vec![([0.0f32; 3], [0.0f32; 3]); spp as usize];
            if (x, y) == glossy {
                bounce[3] = ([360.0; 3], [2.4; 3]);
                bounce[9] = ([380.0; 3], [2.5; 3]);
            }
            let mut radiance = [0.0f32; 3];
            for (r, _) in direct.iter().chain(&bounce) {
                for ch in 0..3 {
                    radiance[ch] += r[ch] / spp as f32;
                }
            }
            b.set_clusters(0, p, &cluster(&direct));
            b.set_clusters(1, p, &cluster(&bounce));
            for layer in 0..2 {
                let i = b.pixel_layer_idx(layer, p);
                b.texture[i] = [1.0; 3];
            }
            b.radiance[p] = radiance;
            b.sample_count[p] = spp;
            b.depth[p] = 1.0;
            b.normal[p] = [0.0, 0.0, 1.0];
        }
    }
    let c = Capture::from_data(&b.build().unwrap()).unwrap();
    let image = filter(&c, Method::Poisson, &FilterParams::paper()).unwrap();
    let neighbour = 2 * w as usize + 3; // (3, 2), next to the highlight
    let (got, path_traced) = (lum(image[neighbour]), lum(c.radiance()[neighbour]));
    assert!(
        got < 1.5 * path_traced,
        "the neighbour of the highlight: filtered {got}, path traced {path_traced}"
    );
}

/// `data` mirrored left to right: every per-pixel array and each pixel's clusters taken
/// from the pixel at the same row and the mirrored column.
fn mirrored(data: &piaf_format::CaptureData) -> piaf_format::CaptureData {
    let (w, h) = (data.header.width as usize, data.header.height as usize);
    let n = w * h;
    let from = |p: usize| (p / w) * w + (w - 1 - p % w);
    let mut m = data.clone();
    m.clusters.clear();
    m.cluster_index = vec![0];
    for layer in 0..data.header.n_layers() {
        for p in 0..n {
            m.clusters
                .extend_from_slice(data.clusters_of(layer, from(p)));
            m.cluster_index.push(m.clusters.len() as u32);
            m.texture[layer * n + p] = data.texture[layer * n + from(p)];
        }
    }
    for p in 0..n {
        m.depth[p] = data.depth[from(p)];
        m.normal[p] = data.normal[from(p)];
        m.emission[p] = data.emission[from(p)];
        m.radiance[p] = data.radiance[from(p)];
        m.sample_count[p] = data.sample_count[from(p)];
    }
    m
}

/// The filters treat the image's columns alike: the mirrored capture gives the mirrored
/// image (to float rounding, the window's sums added in another order). A window or a
/// histogram indexed one column off, or read past a piece's edge, breaks it.
#[test]
fn a_mirrored_capture_gives_the_mirrored_image() {
    for (w, h, seed) in [(37u32, 21u32, 3u64), (70, 9, 4)] {
        let data = random_capture(w, h, 3, 6, 16, seed);
        let (capture, flipped) = (
            Capture::from_data(&data).unwrap(),
            Capture::from_data(&mirrored(&data)).unwrap(),
        );
        for mixing in [Mixing::Consistent, Mixing::Binned] {
            let params = FilterParams {
                mixing,
                ..FilterParams::paper()
            };
            let (a, b) = (
                filter(&capture, Method::Poisson, &params).unwrap(),
                filter(&flipped, Method::Poisson, &params).unwrap(),
            );
            let w = w as usize;
            for (p, v) in a.iter().enumerate() {
                let u = b[(p / w) * w + (w - 1 - p % w)];
                for ch in 0..3 {
                    assert!(
                        (v[ch] - u[ch]).abs() <= 1e-4 * v[ch].abs().max(1e-3),
                        "{w}×{h}, {mixing:?}, pixel {p}: {v:?} against the mirror's {u:?}"
                    );
                }
            }
        }
    }
}
