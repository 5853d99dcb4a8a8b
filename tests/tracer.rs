//! The tracer against closed-form answers (white furnace, a plane under a square light),
//! against itself with another estimator, and its bookkeeping invariants: layer energy
//! sums to the image, R = I · f_s · T per Lambertian sample, counts sum to spp,
//! determinism over thread counts.

use glam::Vec3;
use piaf_format::Capture;
use piaf_tracer::{Estimator, RenderControl, RenderOutput, RenderSettings, Scene, render};

use crate::scenes;
use crate::support::temp_dir;

fn lum(c: [f32; 3]) -> f64 {
    piaf_format::luminance(c) as f64
}

fn mean_and_standard_error(values: &[f64]) -> (f64, f64) {
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0);
    (mean, (var / n).sqrt())
}

fn run(scene: &Scene, spp: u32, seed: u64) -> RenderOutput {
    let mut s = RenderSettings::defaults_for(scene);
    s.spp = spp;
    s.seed = seed;
    render(scene, &s, &RenderControl::default()).unwrap()
}

#[test]
fn white_furnace_gives_le_over_one_minus_albedo() {
    let dir = temp_dir();
    let (albedo, le) = (0.5, 1.0);
    let obj = scenes::furnace(dir.path(), albedo, le, 8);
    let scene = Scene::from_obj(&obj, &dir.path().join("camera.json")).unwrap();
    let out = run(&scene, 32, 1);
    let values: Vec<f64> = out.image.iter().map(|&c| lum(c)).collect();
    let (mean, se) = mean_and_standard_error(&values);
    let expected = le as f64 / (1.0 - albedo as f64);
    assert!(
        (mean - expected).abs() < 4.0 * se + 1e-3,
        "furnace: {mean} ± {se}, expected {expected}"
    );

    // Layers: emission Le, then a·Le, a²·Le and Σ_{k≥3} a^k·Le.
    let capture = Capture::from_parts(&out.capture.as_ref().unwrap().parts()).unwrap();
    capture.verify().unwrap();
    assert!(
        capture
            .emission()
            .iter()
            .all(|e| (lum(*e) - le as f64).abs() < 1e-6)
    );
    let stats = piaf_format::CaptureStatistics::of(&capture);
    let a = albedo as f64;
    let expected_layers = [
        a * le as f64,
        a * a * le as f64,
        a.powi(3) / (1.0 - a) * le as f64,
    ];
    for (l, want) in stats.layers.iter().zip(expected_layers) {
        let got =
            0.2126 * l.mean_radiance[0] + 0.7152 * l.mean_radiance[1] + 0.0722 * l.mean_radiance[2];
        assert!(
            (got - want).abs() < 0.03 * want + 4.0 * se,
            "layer {}: {got}, expected {want}",
            l.name
        );
    }
}

#[test]
fn plane_under_a_square_light_matches_the_form_factor() {
    let dir = temp_dir();
    let (albedo, le, side, height) = (0.5f32, 2.0f32, 1.0f32, 1.0f32);
    let obj = scenes::plane_under_light(dir.path(), albedo, le, side, height, 24);
    let scene = Scene::from_obj(&obj, &dir.path().join("camera.json")).unwrap();
    let out = run(&scene, 64, 2);
    let camera = piaf_tracer::Camera::new(&scene.camera).unwrap();
    let h = side as f64 / 2.0;
    // The lower half of the image sees only the plane; rows go from near the light to
    // far from it, so a bias that grows with distance or grazing angle shows per row.
    let mut all = Vec::new();
    for row in 14..24 {
        let mut rel_errors = Vec::new();
        for col in 0..24 {
            // Expected value averaged over the pixel footprint (box filter), 8 × 8 points.
            let mut expected = 0.0;
            for sy in 0..8 {
                for sx in 0..8 {
                    let d = camera.direction(
                        col as f32 + (sx as f32 + 0.5) / 8.0,
                        row as f32 + (sy as f32 + 0.5) / 8.0,
                    );
                    let t = -camera.eye.y / d.y;
                    let p = camera.eye + t * d;
                    let f = scenes::form_factor_to_parallel_rectangle(
                        -h - p.x as f64,
                        h - p.x as f64,
                        -h - p.z as f64,
                        h - p.z as f64,
                        height as f64,
                    );
                    expected += albedo as f64 * le as f64 * f / 64.0;
                }
            }
            let got = lum(out.image[row * 24 + col]);
            rel_errors.push((got - expected) / expected);
        }
        let (mean, se) = mean_and_standard_error(&rel_errors);
        assert!(
            mean.abs() < 4.5 * se + 2e-3,
            "row {row}: mean relative error {mean} ± {se}"
        );
        all.extend(rel_errors);
    }
    let (mean, se) = mean_and_standard_error(&all);
    assert!(
        mean.abs() < 4.0 * se + 1e-3,
        "mean relative error {mean} ± {se}"
    );
}

#[test]
fn nee_with_mis_and_bsdf_sampling_alone_agree() {
    let dir = temp_dir();
    let obj = scenes::plane_under_light(dir.path(), 0.7, 1.0, 1.0, 1.0, 16);
    let scene = Scene::from_obj(&obj, &dir.path().join("camera.json")).unwrap();
    let mut s = RenderSettings::defaults_for(&scene);
    s.spp = 256;
    let nee = render(&scene, &s, &RenderControl::default()).unwrap();
    s.path.estimator = Estimator::BsdfOnly;
    s.seed = 99;
    let bsdf = render(&scene, &s, &RenderControl::default()).unwrap();
    // Compare 4×4-pixel block means of the plane: difference within 4 standard errors.
    let diffs: Vec<f64> = (8..16)
        .flat_map(|row| (0..16).map(move |col| row * 16 + col))
        .map(|i| lum(nee.image[i]) - lum(bsdf.image[i]))
        .collect();
    let (mean, se) = mean_and_standard_error(&diffs);
    assert!(mean.abs() < 4.0 * se, "NEE+MIS − BSDF-only = {mean} ± {se}");
}

#[test]
fn layer_energy_sums_to_the_path_traced_pixel() {
    let dir = temp_dir();
    let obj = scenes::plane_under_light(dir.path(), 0.5, 1.0, 1.0, 1.0, 12);
    let scene = Scene::from_obj(&obj, &dir.path().join("camera.json")).unwrap();
    let mut s = RenderSettings::defaults_for(&scene);
    s.path.max_depth = 8;
    s.spp = 10; // not a multiple of the batch: the last pass is short
    let out = render(&scene, &s, &RenderControl::default()).unwrap();
    let c = Capture::from_parts(&out.capture.as_ref().unwrap().parts()).unwrap();
    c.verify().unwrap(); // includes: counts of every pixel layer sum to its samples
    for pixel in 0..c.header().n_pixels() {
        assert_eq!(c.sample_count()[pixel], 10);
        let mut sum = Vec3::from_array(c.emission()[pixel]);
        for layer in 0..3 {
            for cl in c.clusters_of(layer, pixel) {
                sum += Vec3::from_array(cl.radiance) / 10.0;
            }
        }
        let want = Vec3::from_array(c.radiance()[pixel]);
        assert!(
            (sum - want).abs().max_element() <= 1e-5 * want.max_element().max(1e-3),
            "pixel {pixel}: {sum} vs {want}"
        );
    }
}

/// A black surface reflects nothing, but its samples still measure the light that
/// reaches it (I, Eqn. 5, leaves the BSDF at x_d out): the filter reads I as a pixel's
/// illumination, and a black texel is not a shadow. With the same seed a black plane's
/// first-layer clusters hold the same irradiance as a grey one's, and no radiance.
#[test]
fn a_black_surface_gathers_the_irradiance_a_grey_one_does() {
    let dir = temp_dir();
    let capture = |albedo: f32| {
        let sub = dir.path().join(format!("albedo-{albedo}"));
        std::fs::create_dir_all(&sub).unwrap();
        let obj = scenes::plane_under_light(&sub, albedo, 1.0, 1.0, 1.0, 8);
        let scene = Scene::from_obj(&obj, &sub.join("camera.json")).unwrap();
        let mut s = RenderSettings::defaults_for(&scene);
        s.spp = 8;
        let out = render(&scene, &s, &RenderControl::default()).unwrap();
        Capture::from_parts(&out.capture.as_ref().unwrap().parts())
            .unwrap()
            .to_data()
    };
    let (black, grey) = (capture(0.0), capture(0.5));
    let (black, grey) = (
        Capture::from_data(&black).unwrap(),
        Capture::from_data(&grey).unwrap(),
    );
    let mut lit = 0.0f32;
    for pixel in 0..grey.header().n_pixels() {
        let (b, g) = (black.clusters_of(0, pixel), grey.clusters_of(0, pixel));
        let irradiance = |c: &[piaf_format::ClusterStatistics]| {
            c.iter()
                .map(|c| (c.n_samples(), c.irradiance, c.min, c.max))
                .collect::<Vec<_>>()
        };
        assert_eq!(irradiance(b), irradiance(g), "pixel {pixel}");
        assert!(b.iter().all(|c| c.radiance == [0.0; 3]), "pixel {pixel}");
        lit += g.iter().map(|c| c.irradiance[1]).sum::<f32>();
    }
    assert!(lit > 0.0, "the plane is lit");
}

#[test]
fn radiance_is_irradiance_times_f_s_times_texture_for_lambertian_samples() {
    let dir = temp_dir();
    let obj = scenes::plane_under_light(dir.path(), 0.6, 1.0, 1.0, 1.0, 8);
    let scene = Scene::from_obj(&obj, &dir.path().join("camera.json")).unwrap();
    let camera = piaf_tracer::Camera::new(&scene.camera).unwrap();
    let settings = piaf_tracer::PathSettings {
        max_depth: 6,
        rr_depth: 3,
        n_layers: 3,
        estimator: Estimator::NeeMis,
        light_sampling: piaf_tracer::LightSampling::OneByPower,
    };
    let mut checked = 0;
    for i in 0..400u64 {
        let mut rng = piaf_tracer::sampler::SampleStream::new(5, i, 0);
        let dir = camera.direction(4.0 + rng.uniform(), 6.0 + rng.uniform());
        let path =
            piaf_tracer::integrator::trace_path(&scene, camera.eye, dir, &mut rng, &settings);
        for layer in 0..3 {
            let (r, i) = (path.radiance[layer], path.irradiance[layer]);
            let want = i * path.texture / std::f32::consts::PI;
            assert!(
                (r - want).abs().max_element() <= 1e-5 * r.max_element().max(1e-6),
                "{r} vs {want}"
            );
            checked += (i.max_element() > 0.0) as u32;
        }
    }
    assert!(checked > 100, "only {checked} lit samples checked");
}

#[test]
fn same_seed_gives_the_same_capture_with_one_or_two_threads() {
    let dir = temp_dir();
    let obj = scenes::furnace(dir.path(), 0.6, 1.0, 12);
    let scene = Scene::from_obj(&obj, &dir.path().join("camera.json")).unwrap();
    let mut runs = Vec::new();
    for threads in [1, 2] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let mut data = pool
            .install(|| run(&scene, 8, 7))
            .capture
            .unwrap()
            .to_data();
        // Timings and host facts may differ; every section must not.
        data.header.timings.clear();
        data.header.metadata.remove("threads");
        runs.push(data);
    }
    assert_eq!(runs[0], runs[1]);
    let other_seed = run(&scene, 8, 8).capture.unwrap().to_data();
    assert_ne!(other_seed.clusters, runs[0].clusters);
}

/// Regression: rays with exactly zero direction components (straight down) used to miss
/// flat geometry in the BVH.
#[test]
fn axis_aligned_rays_hit_flat_geometry() {
    let dir = temp_dir();
    let obj = scenes::plane_under_light(dir.path(), 0.5, 2.0, 1.0, 1.0, 8);
    let scene = Scene::from_obj(&obj, &dir.path().join("camera.json")).unwrap();
    for (o, d) in [
        (Vec3::new(0.0, 0.3, 2.0), -Vec3::Y),
        (Vec3::new(0.0, 0.5, 0.0), Vec3::Y),
        (Vec3::new(3.0, 0.5, 0.0), -Vec3::Y),
    ] {
        let hit = scene
            .intersect(o, d, f32::INFINITY)
            .expect("axis-aligned ray hits");
        assert!((hit.t - if d.y > 0.0 { 0.5 } else { o.y }).abs() < 1e-5);
    }
}

/// Clustering only observes the samples: the image is the same with it off.
#[test]
fn clustering_does_not_change_the_path_traced_image() {
    let dir = temp_dir();
    let obj = scenes::plane_under_light(dir.path(), 0.5, 1.0, 1.0, 1.0, 8);
    let scene = Scene::from_obj(&obj, &dir.path().join("camera.json")).unwrap();
    let mut s = RenderSettings::defaults_for(&scene);
    s.spp = 8;
    let with = render(&scene, &s, &RenderControl::default()).unwrap();
    s.clusters = None;
    let without = render(&scene, &s, &RenderControl::default()).unwrap();
    assert!(without.capture.is_none());
    assert_eq!(with.image, without.image);
    assert_eq!(with.n_rays, without.n_rays);
    assert!(with.n_rays > 8 * 64);
}

#[test]
fn bundled_scenes_load_and_render_at_4_spp() {
    for name in ["cornell", "spheres", "bars", "water"] {
        let path = crate::support::repo_root()
            .join("scenes")
            .join(name)
            .join("scene.toml");
        let scene = Scene::from_scene_file(&path).unwrap();
        assert!(scene.warnings.is_empty(), "{name}: {:?}", scene.warnings);
        let mut s = RenderSettings::defaults_for(&scene);
        (s.width, s.height, s.spp) = (16, 16, 4);
        let out = render(&scene, &s, &RenderControl::default()).unwrap();
        let c = Capture::from_parts(&out.capture.as_ref().unwrap().parts()).unwrap();
        c.verify().unwrap();
        let mean: f64 = out.image.iter().map(|&p| lum(p)).sum::<f64>() / 256.0;
        assert!(mean > 0.0 && mean.is_finite(), "{name}: mean {mean}");
    }
}

/// The cross-check on `spheres` pixels (glossy metals, a mirror, textures): NEE
/// with MIS and BSDF sampling alone estimate the same image.
#[test]
fn nee_with_mis_and_bsdf_sampling_alone_agree_on_spheres() {
    let path = crate::support::repo_root().join("scenes/spheres/scene.toml");
    let scene = Scene::from_scene_file(&path).unwrap();
    let mut s = RenderSettings::defaults_for(&scene);
    (s.width, s.height, s.spp) = (12, 12, 128);
    s.clusters = None;
    let nee = render(&scene, &s, &RenderControl::default()).unwrap();
    s.path.estimator = Estimator::BsdfOnly;
    (s.spp, s.seed) = (2048, 1);
    let bsdf = render(&scene, &s, &RenderControl::default()).unwrap();
    let diffs: Vec<f64> = nee
        .image
        .iter()
        .zip(&bsdf.image)
        .map(|(&a, &b)| lum(a) - lum(b))
        .collect();
    let (mean, se) = mean_and_standard_error(&diffs);
    let level = nee.image.iter().map(|&p| lum(p)).sum::<f64>() / 144.0;
    assert!(
        mean.abs() < 4.0 * se + 0.01 * level,
        "NEE+MIS − BSDF-only = {mean} ± {se} (image mean {level})"
    );
}

#[test]
fn unused_mtl_statements_warn_once_and_missing_files_are_named() {
    let dir = temp_dir();
    let obj = scenes::plane_under_light(dir.path(), 0.5, 1.0, 1.0, 1.0, 8);
    let mtl = dir.path().join("plane.mtl");
    let text = std::fs::read_to_string(&mtl).unwrap();
    std::fs::write(&mtl, format!("{text}\nNs 10\nNs 20\nd 1\n")).unwrap();
    let scene = Scene::from_obj(&obj, &dir.path().join("camera.json")).unwrap();
    let ns: Vec<_> = scene
        .warnings
        .iter()
        .filter(|w| w.contains("`Ns`"))
        .collect();
    assert_eq!(ns.len(), 1, "{:?}", scene.warnings);
    assert!(ns[0].contains("plane.mtl"));
    assert!(scene.warnings.iter().any(|w| w.contains("`d`")));

    // A texture that is missing, then one that is not a PNG.
    std::fs::write(&mtl, format!("{text}\nnewmtl floor\nmap_Kd bricks.png\n")).unwrap();
    let err = Scene::from_obj(&obj, &dir.path().join("camera.json")).unwrap_err();
    assert!(err.to_string().contains("bricks.png"), "{err}");
    std::fs::write(dir.path().join("bricks.png"), b"not a png").unwrap();
    let err = Scene::from_obj(&obj, &dir.path().join("camera.json")).unwrap_err();
    assert!(
        err.to_string().contains("bricks.png") && err.to_string().contains("PNG"),
        "{err}"
    );

    // A missing OBJ.
    let err = Scene::from_obj(
        &dir.path().join("nope.obj"),
        &dir.path().join("camera.json"),
    )
    .unwrap_err();
    assert!(err.to_string().contains("nope.obj"), "{err}");
}

/// Sampling every light at every vertex and one light by power estimate the same image.
#[test]
fn every_light_and_one_light_by_power_agree_on_bars() {
    let scene = Scene::from_scene_file(&crate::support::repo_root().join("scenes/bars/scene.toml"))
        .unwrap();
    let mut s = RenderSettings::defaults_for(&scene);
    (s.width, s.height, s.spp, s.clusters) = (16, 16, 256, None);
    let one = render(&scene, &s, &RenderControl::default()).unwrap();
    s.path.light_sampling = piaf_tracer::LightSampling::EveryLight;
    s.seed = 5;
    let every = render(&scene, &s, &RenderControl::default()).unwrap();
    let diffs: Vec<f64> = one
        .image
        .iter()
        .zip(&every.image)
        .map(|(&a, &b)| lum(a) - lum(b))
        .collect();
    let (mean, se) = mean_and_standard_error(&diffs);
    assert!(
        mean.abs() < 4.0 * se,
        "one by power − every light = {mean} ± {se}"
    );
    assert!(
        every.n_rays > one.n_rays,
        "every light traces more shadow rays"
    );
}
