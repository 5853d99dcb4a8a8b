//! One path sample: a unidirectional path tracer with next event estimation at every
//! non-specular vertex, BSDF importance sampling, multiple importance sampling (power
//! heuristic) between the two, and Russian roulette. Each light contribution is split
//! into the layer of the vertex it lights (Doidge & Jones §4.1):
//!
//! - R_v (Eqn. 4): the ordinary contribution, full throughput times f_r · cos · L / pdf.
//! - I_v (Eqn. 5): the same without the throughput before d and without f_r(x_d), where
//!   d is the first non-specular vertex; for v = d it is cos_d · L_i / pdf.
//!
//! Emission reached before any non-specular vertex (seen directly, or through mirrors
//! and glass) goes to its own buffer: it is neither clustered nor filtered. Depth
//! follows Mitsuba: a path of k segments reaches vertex x_k; `max_depth` bounds k.

use glam::Vec3;

use crate::bsdf::{Bsdf, Frame};
use crate::sampler::SampleStream;
use crate::scene::{Hit, LightStrategy, Scene};

/// Most layers the tracer can split into.
pub const MAX_TRACE_LAYERS: usize = 8;

/// How light is gathered.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Estimator {
    /// Next event estimation and BSDF sampling, combined with MIS (the default).
    NeeMis,
    /// BSDF sampling only: emission counts only where a path hits it. Unbiased, noisier;
    /// used to cross-check the default estimator.
    BsdfOnly,
}

/// How next event estimation chooses lights.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LightSampling {
    /// One sample on every light (the triangles of one emissive material) at every
    /// vertex, summed. A sample's I then holds the light of all sources, so its luminance
    /// differs because of shadows, not because of which light was picked. Far less noise
    /// with several lights (`docs/filter.md`), one shadow ray per light.
    EveryLight,
    /// One emitter triangle per vertex, chosen by power (the default): one shadow ray,
    /// but each sample's luminance depends on the light it picked.
    OneByPower,
}

/// Knobs of one path.
#[derive(Debug, Clone, Copy)]
pub struct PathSettings {
    /// Most path segments from the camera (Mitsuba's `max_depth`), ≥ 1.
    pub max_depth: u32,
    /// Russian roulette starts after this many bounces.
    pub rr_depth: u32,
    /// Layers: vertex v goes to layer min(v, n_layers) − 1.
    pub n_layers: usize,
    pub estimator: Estimator,
    pub light_sampling: LightSampling,
}

/// What one path contributes to its pixel.
#[derive(Debug, Clone, Default)]
pub struct PathSample {
    /// Emission reached before any non-specular vertex.
    pub emission: Vec3,
    /// Σ R_v per layer (Eqn. 4).
    pub radiance: [Vec3; MAX_TRACE_LAYERS],
    /// Σ I_v per layer (Eqn. 5).
    pub irradiance: [Vec3; MAX_TRACE_LAYERS],
    /// Whether the path had a vertex v ≥ d in the layer that could gather light.
    pub contributes: [bool; MAX_TRACE_LAYERS],
    /// The texture term T = f_t(d) · Π_{n<d} f_t(n) f_s(n) of this path (zero without d).
    pub texture: Vec3,
    /// Distance to and camera-facing shading normal at the first hit.
    pub first_hit: Option<(f32, Vec3)>,
    /// Rays traced (closest-hit and shadow).
    pub n_rays: u32,
}

impl PathSample {
    /// The ordinary path-traced estimate: emission plus every layer's radiance.
    pub fn total(&self) -> Vec3 {
        self.emission + self.radiance.iter().copied().sum::<Vec3>()
    }
}

fn power_heuristic(a: f32, b: f32) -> f32 {
    let (a2, b2) = (a * a, b * b);
    if a2 + b2 > 0.0 { a2 / (a2 + b2) } else { 0.0 }
}

/// Traces one path from `origin` along unit `dir`, drawing numbers from `rng`.
pub fn trace_path(
    scene: &Scene,
    origin: Vec3,
    dir: Vec3,
    rng: &mut SampleStream,
    s: &PathSettings,
) -> PathSample {
    let mut out = PathSample::default();
    let layer_of = |v: u32| (v as usize).min(s.n_layers) - 1;
    let use_nee = s.estimator == Estimator::NeeMis;

    let (mut origin, mut dir) = (origin, dir);
    // Full throughput, and the throughput after d that leaves out f_r(x_d) (for I_v).
    let mut beta = Vec3::ONE;
    let mut beta_irr = Vec3::ZERO;
    // The throughput Russian roulette and the end of the path go by: `beta`, except on a
    // path whose x_d is a black texel, whose `beta` is 0 from there on while its I still
    // gathers light (Eqn. 5 leaves f_r(x_d) out); there x_d counts as white. Bit for bit
    // `beta` on every other path.
    let mut beta_rr = Vec3::ONE;
    let mut d: Option<u32> = None;
    let mut prev_pdf = 0.0f32;
    let mut prev_delta = true;
    // Product of η² over the refractions so far: Russian roulette judges the throughput
    // without the 1/η² radiance scaling, as Mitsuba does, so paths that enter water are
    // not killed more often than paths that do not.
    let mut eta_scale = 1.0f32;

    for v in 1..=s.max_depth {
        out.n_rays += 1;
        let Some(hit) = scene.intersect(origin, dir, f32::INFINITY) else {
            break;
        };
        let material = scene.material_of(hit.triangle);
        if v == 1 {
            let n = if hit.ns.dot(dir) > 0.0 {
                -hit.ns
            } else {
                hit.ns
            };
            out.first_hit = Some((hit.t, n));
        }

        // Emission reached at x_v lights x_{v-1}. Emitters are one-sided (winding).
        let cos_light = hit.ng.dot(-dir);
        if material.is_emissive() && cos_light > 0.0 {
            let le = material.emission;
            let w = if prev_delta || !use_nee {
                1.0
            } else {
                let pdf_area = match s.light_sampling {
                    LightSampling::EveryLight => {
                        scene.lights.pdf_area_in_group[hit.triangle as usize]
                    }
                    LightSampling::OneByPower => scene.lights.pdf_area[hit.triangle as usize],
                };
                let pdf_light = pdf_area * hit.t * hit.t / cos_light;
                power_heuristic(prev_pdf, pdf_light)
            };
            match d {
                None => out.emission += beta * le,
                Some(_) => {
                    let layer = layer_of(v - 1);
                    out.radiance[layer] += beta * le * w;
                    out.irradiance[layer] += beta_irr * le * w;
                }
            }
        }
        if v >= s.max_depth {
            break; // another segment would exceed max_depth
        }

        let bsdf = scene.bsdf_at(&hit);
        let wo_world = -dir;
        // Two-sided surfaces see the same material from the back; glass keeps its outward
        // normal so that it knows whether the path enters or leaves.
        let n_shading = match bsdf {
            Bsdf::Dielectric { .. } => hit.ns,
            _ if hit.ns.dot(wo_world) < 0.0 => -hit.ns,
            _ => hit.ns,
        };
        let frame = Frame::new(n_shading);
        let wo = frame.to_local(wo_world);

        if !bsdf.is_specular() && d.is_none() {
            d = Some(v);
            out.texture = beta * bsdf.texture_colour();
        }
        // A black texel at x_d: R is 0 from here on, but the light that reaches it is what
        // its neighbours see, so its samples keep gathering I with the texel taken as
        // white (`Bsdf::untextured`). Without it a black texel's samples read as shadow
        // to the filter and darken the lit pixels beside it (docs/filter.md, "Black
        // texels"). Not on an emitter (a light's surface is black in most scenes; what
        // lights it is no pixel's illumination), so that a path ending on a light costs
        // what it did.
        let black_d =
            d == Some(v) && !material.is_emissive() && bsdf.texture_colour().max_element() <= 0.0;
        let untextured = black_d.then(|| bsdf.untextured());
        if d.is_some() {
            out.contributes[layer_of(v)] = true;
        }

        if use_nee {
            let (strategies, pdf_area) = match s.light_sampling {
                LightSampling::EveryLight => {
                    (&scene.lights.groups[..], &scene.lights.pdf_area_in_group)
                }
                LightSampling::OneByPower => (
                    std::slice::from_ref(&scene.lights.by_power),
                    &scene.lights.pdf_area,
                ),
            };
            for strategy in strategies {
                // Three numbers per strategy whether or not a light is sampled, so that the
                // dimension count per vertex is fixed.
                let u = (rng.uniform(), rng.uniform(), rng.uniform());
                if bsdf.is_specular() {
                    continue;
                }
                let Some(c) = sample_light(
                    scene,
                    strategy,
                    pdf_area,
                    &hit,
                    (&bsdf, untextured.as_ref()),
                    &frame,
                    wo,
                    u,
                    &mut out.n_rays,
                ) else {
                    continue;
                };
                let layer = layer_of(v);
                out.radiance[layer] += beta * c.full;
                if d == Some(v) {
                    out.irradiance[layer] += c.without_f; // Eqn. 5 at v = d
                } else {
                    out.irradiance[layer] += beta_irr * c.full;
                }
            }
        }

        let u_lobe = rng.uniform();
        let u = rng.uniform2();
        let Some(sample) = bsdf.sample(wo, u_lobe, u) else {
            break;
        };
        if d == Some(v) {
            beta_irr = Vec3::splat(sample.cos_over_pdf);
        } else if d.is_some() {
            beta_irr *= sample.weight;
        }
        beta *= sample.weight;
        beta_rr *= match untextured.and_then(|b| b.sample(wo, u_lobe, u)) {
            Some(white) => white.weight,
            None => sample.weight,
        };
        prev_pdf = sample.pdf;
        prev_delta = sample.is_delta;
        eta_scale *= sample.eta * sample.eta;

        let wi_world = frame.to_world(sample.wi);
        let side = if hit.ng.dot(wi_world) >= 0.0 {
            hit.ng
        } else {
            -hit.ng
        };
        origin = hit.p + side * scene.epsilon;
        dir = wi_world.normalize();

        // Russian roulette after `rr_depth` bounces.
        let u_rr = rng.uniform();
        if v >= s.rr_depth {
            let q = (beta_rr.max_element() * eta_scale).min(0.95);
            if q.is_nan() || q <= 0.0 || u_rr >= q {
                break;
            }
            beta /= q;
            beta_irr /= q;
            beta_rr /= q;
        }
        if beta_rr.max_element() <= 0.0 {
            break;
        }
    }
    out
}

struct LightContribution {
    /// f · cos · Le / pdf · w
    full: Vec3,
    /// cos · Le / pdf · w (no BSDF)
    without_f: Vec3,
}

/// Next event estimation with one strategy: an emitter triangle chosen by power, then a
/// point uniformly by area.
#[allow(clippy::too_many_arguments)]
fn sample_light(
    scene: &Scene,
    strategy: &LightStrategy,
    pdf_area: &[f32],
    hit: &Hit,
    (bsdf, untextured): (&Bsdf, Option<&Bsdf>),
    frame: &Frame,
    wo: glam::Vec3,
    (u_pick, u1, u2): (f32, f32, f32),
    n_rays: &mut u32,
) -> Option<LightContribution> {
    let k = strategy
        .cdf
        .partition_point(|&c| c <= u_pick)
        .min(strategy.cdf.len() - 1);
    let id = strategy.triangles[k] as usize;
    let tri = &scene.triangles[id];
    let su = u1.sqrt();
    let (b0, b1) = (1.0 - su, u2 * su);
    let q = b0 * tri.p[0] + b1 * tri.p[1] + (1.0 - b0 - b1) * tri.p[2];
    let to = q - hit.p;
    let dist2 = to.length_squared();
    let dist = dist2.sqrt();
    if dist.is_nan() || dist <= 0.0 {
        return None;
    }
    let wi = to / dist;
    let cos_light = tri.ng.dot(-wi);
    if cos_light <= 0.0 {
        return None;
    }
    let wi_local = frame.to_local(wi);
    let (f, pdf_bsdf) = bsdf.eval(wo, wi_local);
    // At a black texel of x_d (`untextured` given) the light still counts for I.
    let reflects = |b: &Bsdf| b.eval(wo, wi_local).0.max_element() > 0.0;
    if f.max_element() <= 0.0 && !untextured.is_some_and(reflects) {
        return None;
    }
    // Both ends are pushed off their surfaces along their normals, toward each other, so
    // that neither the receiver nor the light itself counts as an occluder.
    let side = if hit.ng.dot(wi) >= 0.0 {
        hit.ng
    } else {
        -hit.ng
    };
    let origin = hit.p + side * scene.epsilon;
    let target = q + tri.ng * scene.epsilon;
    let shadow = target - origin;
    let shadow_len = shadow.length();
    *n_rays += 1;
    if shadow_len > 0.0 && scene.occluded(origin, shadow / shadow_len, shadow_len * (1.0 - 1e-5)) {
        return None;
    }
    let pdf_light = pdf_area[id] * dist2 / cos_light;
    let w = power_heuristic(pdf_light, pdf_bsdf);
    let le = scene.materials[tri.material as usize].emission;
    let without_f = le * (wi_local.z * w / pdf_light);
    Some(LightContribution {
        full: f * without_f,
        without_f,
    })
}
