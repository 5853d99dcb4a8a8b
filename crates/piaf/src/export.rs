//! `export`: every buffer of a capture as images people open in their viewers — one EXR
//! with named channels (grouped as tev, Nuke and Blender's compositor group them), or a
//! PFM of one RGB buffer for Open Image Denoise's own tools.

use std::path::Path;

use piaf_format::Capture;

use crate::error::{Error, Result};
use crate::open::ReadMode;
use crate::outputs::{FileKind, OutputSet};

/// One group of channels: its name and its (channel suffix, values) pairs.
struct Group {
    name: String,
    channels: Vec<(&'static str, Vec<f32>)>,
}

fn rgb_group(name: &str, pixels: impl Iterator<Item = [f32; 3]>) -> Group {
    let (mut r, mut g, mut b) = (Vec::new(), Vec::new(), Vec::new());
    for p in pixels {
        r.push(p[0]);
        g.push(p[1]);
        b.push(p[2]);
    }
    Group {
        name: name.into(),
        channels: vec![("R", r), ("G", g), ("B", b)],
    }
}

/// A layer's name as a channel prefix: no dots or spaces, which viewers read as nesting.
fn channel_name(layer: &str) -> String {
    layer
        .chars()
        .map(|c| {
            if c.is_alphanumeric() || c == '-' {
                c
            } else {
                '_'
            }
        })
        .collect()
}

/// Every buffer of the capture, in the order the EXR lists them.
fn groups(capture: &Capture) -> Vec<Group> {
    let h = capture.header();
    let n = h.n_pixels();
    let spp = h.samples_per_pixel.max(1) as f32;
    let mut groups = vec![
        rgb_group("beauty", capture.radiance().iter().copied()),
        rgb_group("emission", capture.emission().iter().copied()),
        rgb_group("albedo", piaf_filter::albedo(capture).into_iter()),
        Group {
            name: "normal".into(),
            channels: (0..3)
                .zip(["X", "Y", "Z"])
                .map(|(c, s)| (s, capture.normal().iter().map(|v| v[c]).collect()))
                .collect(),
        },
        Group {
            name: "depth".into(),
            channels: vec![("Z", capture.depth().to_vec())],
        },
        Group {
            name: "samples".into(),
            channels: vec![(
                "Y",
                capture.sample_count().iter().map(|&c| c as f32).collect(),
            )],
        },
    ];
    for (layer, description) in h.layers.iter().enumerate() {
        let prefix = channel_name(&description.name);
        let clusters = capture.layer_clusters(layer);
        let sum = |pick: fn(&piaf_format::ClusterStatistics) -> [f32; 3]| {
            (0..n).map(move |p| {
                let mut total = [0.0f32; 3];
                for c in clusters.of(p) {
                    let v = pick(c);
                    (0..3).for_each(|k| total[k] += v[k]);
                }
                total.map(|t| t / spp)
            })
        };
        groups.push(rgb_group(
            &format!("{prefix}_radiance"),
            sum(|c| c.radiance),
        ));
        groups.push(rgb_group(
            &format!("{prefix}_irradiance"),
            sum(|c| c.irradiance),
        ));
        groups.push(rgb_group(
            &format!("{prefix}_texture"),
            capture.texture_of_layer(layer).iter().copied(),
        ));
        groups.push(Group {
            name: format!("{prefix}_clusters"),
            channels: vec![("Y", (0..n).map(|p| clusters.of(p).len() as f32).collect())],
        });
        // The share of the pixel layer's samples that noise removal flagged.
        groups.push(Group {
            name: format!("{prefix}_outliers"),
            channels: vec![(
                "Y",
                (0..n)
                    .map(|p| {
                        let of = clusters.of(p);
                        let flagged: u32 = of
                            .iter()
                            .filter(|c| c.is_outlier())
                            .map(|c| c.n_samples())
                            .sum();
                        let all: u32 = of.iter().map(|c| c.n_samples()).sum();
                        if all == 0 {
                            0.0
                        } else {
                            flagged as f32 / all as f32
                        }
                    })
                    .collect(),
            )],
        });
    }
    groups
}

/// What an export wrote.
#[derive(Debug, Clone)]
pub struct Exported {
    /// The channel groups written (`beauty`, `normal`, `direct_radiance`, …).
    pub groups: Vec<String>,
}

/// Writes the capture at `path` as `out`: an `.exr` with every channel group (or only
/// those named in `only`), or a `.pfm` of one RGB group (`beauty` unless `only` names
/// another).
pub fn export(path: &Path, out: &Path, only: &[String], read: ReadMode) -> Result<Exported> {
    let pfm = out
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("pfm"));
    let mut outputs = OutputSet::new(&[path]);
    outputs.plan(
        "--out",
        out,
        if pfm { FileKind::Pfm } else { FileKind::Exr },
    )?;
    let capture = read.open(path, false)?;
    let (w, h) = (capture.header().width, capture.header().height);
    let all = groups(&capture);
    let names: Vec<String> = all.iter().map(|g| g.name.clone()).collect();
    if let Some(unknown) = only.iter().find(|o| !names.contains(o)) {
        return Err(Error::parameter(format!(
            "--layer {unknown}: this capture has {}",
            names.join(", ")
        )));
    }
    let picked: Vec<Group> = all
        .into_iter()
        .filter(|g| only.is_empty() || only.contains(&g.name))
        .collect();
    let bytes = if pfm {
        let beauty = "beauty".to_string();
        let name = match only {
            [] => &beauty,
            [one] => one,
            _ => {
                return Err(Error::parameter(
                    "a PFM holds one RGB image: give one --layer",
                ));
            }
        };
        let group = picked
            .iter()
            .find(|g| &g.name == name)
            .filter(|g| g.channels.len() == 3)
            .ok_or_else(|| {
                Error::parameter(format!(
                    "--layer {name} is not an RGB image; a PFM holds one"
                ))
            })?;
        let rgb: Vec<[f32; 3]> = (0..(w * h) as usize)
            .map(|i| [0, 1, 2].map(|c| group.channels[c].1[i]))
            .collect();
        piaf_metrics::encode_pfm(w, h, &rgb)
    } else {
        let channels = picked
            .iter()
            .flat_map(|g| {
                g.channels.iter().map(|(suffix, values)| {
                    // The beauty pass is the image's own R, G, B: what a viewer shows first.
                    let name = if g.name == "beauty" {
                        suffix.to_string()
                    } else {
                        format!("{}.{suffix}", g.name)
                    };
                    (name, values.clone())
                })
            })
            .collect();
        piaf_metrics::encode_exr_channels(out, w, h, channels)?
    };
    outputs.stage_bytes(out, &bytes)?;
    outputs.commit()?;
    Ok(Exported {
        groups: picked.into_iter().map(|g| g.name).collect(),
    })
}
