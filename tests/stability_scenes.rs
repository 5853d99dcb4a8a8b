//! The stability suite's scenes as scenegen writes them: each loads in the tracer from its
//! `scene.toml`, with the triangles, materials and camera the suite expects.

use glam::Vec3;
use piaf_tracer::Scene;
use piaf_tracer::scene::MaterialKind;

use crate::support::temp_dir;

fn load(name: &str) -> Scene {
    let dir = temp_dir();
    let files = piaf_scenegen::stability_scene_files(name).unwrap();
    piaf_scenegen::write_scene_files(dir.path(), &files).unwrap();
    Scene::from_scene_file(&dir.path().join("scene.toml")).unwrap()
}

/// A scene's name, triangle count and materials as (name, is emissive).
type Expected = (&'static str, usize, &'static [(&'static str, bool)]);

#[test]
fn every_stability_scene_loads_with_its_triangles_materials_and_camera() {
    let expected: [Expected; 3] = [
        (
            "tiny-light",
            8,
            &[
                ("floor", false),
                ("sky", true),
                ("mirror", false),
                ("tiny", true),
            ],
        ),
        ("black-texture", 4, &[("floor", false), ("light", true)]),
        ("indirect-only", 12, &[("white", false), ("light", true)]),
    ];
    assert_eq!(
        expected.map(|e| e.0),
        piaf_scenegen::STABILITY_SCENE_NAMES,
        "every stability scene is checked"
    );
    for (name, n_triangles, materials) in expected {
        let scene = load(name);
        assert_eq!(scene.name, name);
        assert!(scene.warnings.is_empty(), "{name}: {:?}", scene.warnings);
        assert_eq!(scene.n_triangles(), n_triangles, "{name}");
        let got: Vec<(&str, bool)> = scene
            .materials
            .iter()
            .map(|m| (m.name.as_str(), m.is_emissive()))
            .collect();
        assert_eq!(got, materials, "{name}");
        let c = &scene.camera;
        assert_eq!(
            (c.eye, c.target, c.up, c.fov_y_deg, c.width, c.height),
            (
                [0.0, 2.2, -3.2],
                [0.0, 0.3, 0.0],
                [0.0, 1.0, 0.0],
                50.0,
                64,
                64
            ),
            "{name}"
        );
        // No max_depth and no spp: the tracer's defaults.
        assert_eq!((c.max_depth, scene.default_spp), (None, None), "{name}");
    }
}

#[test]
fn stability_materials_have_their_values() {
    let tiny = load("tiny-light");
    let kind = |s: &Scene, i: usize| s.materials[i].kind.clone();
    assert_eq!(
        kind(&tiny, 0),
        MaterialKind::Diffuse {
            kd: Vec3::splat(0.7),
            texture: None
        }
    );
    assert_eq!(
        kind(&tiny, 2),
        MaterialKind::Mirror {
            ks: Vec3::splat(0.9)
        }
    );
    assert_eq!(tiny.materials[3].emission, Vec3::splat(2000.0));
    let black = load("black-texture");
    assert_eq!(
        kind(&black, 0),
        MaterialKind::Diffuse {
            kd: Vec3::ZERO,
            texture: Some(0)
        }
    );
    assert_eq!(black.materials[1].emission, Vec3::splat(6.0));
    let indirect = load("indirect-only");
    assert_eq!(indirect.materials[1].emission, Vec3::splat(30.0));
}
