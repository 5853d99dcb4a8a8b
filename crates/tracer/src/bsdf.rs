//! The four surface models the bundled scenes need, evaluated and sampled in a local
//! shading frame: Lambertian diffuse, GGX rough conductor (Mitsuba's `roughconductor`
//! with a constant reflectance Ks, visible-normal sampling, separable Smith shadowing),
//! a tinted perfect mirror and a smooth dielectric with exact unpolarised Fresnel.
//!
//! Each model also reports its split `f_r = f_t · f_s` (docs/algorithm.md §1): the texture
//! colour f_t (albedo or Ks) is what the capture's texture buffer T records.

use std::f32::consts::{FRAC_1_PI, PI};

use glam::Vec3;

/// A surface model with its parameters resolved at the hit point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Bsdf {
    Diffuse { albedo: Vec3 },
    Conductor { ks: Vec3, alpha: f32 },
    Mirror { ks: Vec3 },
    Dielectric { eta: f32 },
}

/// A sampled incident direction.
#[derive(Debug, Clone, Copy)]
pub struct BsdfSample {
    /// Local frame (z = shading normal).
    pub wi: Vec3,
    /// f · |cos θi| / pdf.
    pub weight: Vec3,
    /// |cos θi| / pdf: the weight without f (Eqn. 5 leaves out the BSDF at x_d).
    pub cos_over_pdf: f32,
    /// Solid-angle pdf; meaningless when `is_delta`.
    pub pdf: f32,
    pub is_delta: bool,
    /// Relative index η_t/η_i crossed by a refraction, 1 otherwise (for Russian roulette).
    pub eta: f32,
}

impl Bsdf {
    /// Delta distributions take no light samples and never start a layer (d).
    pub fn is_specular(&self) -> bool {
        matches!(self, Bsdf::Mirror { .. } | Bsdf::Dielectric { .. })
    }

    /// The texture factor f_t of the split f_r = f_t · f_s.
    pub fn texture_colour(&self) -> Vec3 {
        match *self {
            Bsdf::Diffuse { albedo } => albedo,
            Bsdf::Conductor { ks, .. } | Bsdf::Mirror { ks } => ks,
            Bsdf::Dielectric { .. } => Vec3::ONE,
        }
    }

    /// The same BSDF with a white texture colour (f_s alone, `texture_colour` = 1): what
    /// a black texel would reflect if it were white, for the irradiance of Eqn. 5, which
    /// leaves the BSDF at x_d out. Sampling it draws the same direction from the same
    /// numbers.
    pub fn untextured(&self) -> Bsdf {
        match *self {
            Bsdf::Diffuse { .. } => Bsdf::Diffuse { albedo: Vec3::ONE },
            Bsdf::Conductor { alpha, .. } => Bsdf::Conductor {
                ks: Vec3::ONE,
                alpha,
            },
            Bsdf::Mirror { .. } => Bsdf::Mirror { ks: Vec3::ONE },
            Bsdf::Dielectric { eta } => Bsdf::Dielectric { eta },
        }
    }

    /// f(wo, wi) and the pdf of sampling wi, both in the local frame; zero for deltas
    /// and for directions on opposite sides.
    pub fn eval(&self, wo: Vec3, wi: Vec3) -> (Vec3, f32) {
        if wo.z <= 0.0 || wi.z <= 0.0 {
            return (Vec3::ZERO, 0.0);
        }
        match *self {
            Bsdf::Diffuse { albedo } => (albedo * FRAC_1_PI, wi.z * FRAC_1_PI),
            Bsdf::Conductor { ks, alpha } => {
                let h = (wo + wi).normalize();
                let d = ggx_d(h, alpha);
                let g = smith_g1(wo, h, alpha) * smith_g1(wi, h, alpha);
                let f = ks * (d * g / (4.0 * wo.z * wi.z));
                let pdf =
                    smith_g1(wo, h, alpha) * wo.dot(h).max(0.0) * d / wo.z / (4.0 * wi.dot(h));
                (f, pdf)
            }
            Bsdf::Mirror { .. } | Bsdf::Dielectric { .. } => (Vec3::ZERO, 0.0),
        }
    }

    /// Samples wi given wo (local frame) and three uniform numbers; `None` when the
    /// sample carries no energy.
    pub fn sample(&self, wo: Vec3, u_lobe: f32, u: (f32, f32)) -> Option<BsdfSample> {
        match *self {
            Bsdf::Diffuse { albedo } => {
                if wo.z <= 0.0 {
                    return None;
                }
                let wi = cosine_hemisphere(u);
                let pdf = wi.z * FRAC_1_PI;
                if pdf <= 0.0 {
                    return None;
                }
                Some(BsdfSample {
                    wi,
                    weight: albedo,
                    cos_over_pdf: PI,
                    pdf,
                    is_delta: false,
                    eta: 1.0,
                })
            }
            Bsdf::Conductor { alpha, .. } => {
                if wo.z <= 0.0 {
                    return None;
                }
                let h = sample_ggx_visible_normal(wo, alpha, u);
                let wi = reflect(wo, h);
                if wi.z <= 0.0 {
                    return None;
                }
                let (f, pdf) = self.eval(wo, wi);
                if pdf <= 0.0 || !pdf.is_finite() {
                    return None;
                }
                Some(BsdfSample {
                    wi,
                    weight: f * wi.z / pdf,
                    cos_over_pdf: wi.z / pdf,
                    pdf,
                    is_delta: false,
                    eta: 1.0,
                })
            }
            Bsdf::Mirror { ks } => {
                if wo.z <= 0.0 {
                    return None;
                }
                let wi = Vec3::new(-wo.x, -wo.y, wo.z);
                Some(BsdfSample {
                    wi,
                    weight: ks,
                    cos_over_pdf: 1.0,
                    pdf: 1.0,
                    is_delta: true,
                    eta: 1.0,
                })
            }
            Bsdf::Dielectric { eta } => {
                // The shading normal points outside: wo.z > 0 means arriving from outside.
                let entering = wo.z > 0.0;
                let eta_ti = if entering { eta } else { 1.0 / eta };
                let cos_i = wo.z.abs();
                let (f, cos_t) = fresnel_dielectric(cos_i, eta_ti);
                if u_lobe < f {
                    let wi = Vec3::new(-wo.x, -wo.y, wo.z);
                    Some(BsdfSample {
                        wi,
                        weight: Vec3::ONE,
                        cos_over_pdf: 1.0,
                        pdf: 1.0,
                        is_delta: true,
                        eta: 1.0,
                    })
                } else {
                    let side = if entering { 1.0 } else { -1.0 };
                    let wi = Vec3::new(-wo.x / eta_ti, -wo.y / eta_ti, -side * cos_t);
                    // Radiance is compressed into the denser medium (as Mitsuba does).
                    let scale = 1.0 / (eta_ti * eta_ti);
                    Some(BsdfSample {
                        wi: wi.normalize(),
                        weight: Vec3::splat(scale),
                        cos_over_pdf: 1.0,
                        pdf: 1.0,
                        is_delta: true,
                        eta: eta_ti,
                    })
                }
            }
        }
    }
}

/// Exact unpolarised Fresnel reflectance for incidence cosine `cos_i` ≥ 0 and relative
/// index `eta_ti` = η_t/η_i; returns (F, cos θt). Total internal reflection gives F = 1.
pub fn fresnel_dielectric(cos_i: f32, eta_ti: f32) -> (f32, f32) {
    let sin2_t = (1.0 - cos_i * cos_i).max(0.0) / (eta_ti * eta_ti);
    if sin2_t >= 1.0 {
        return (1.0, 0.0);
    }
    let cos_t = (1.0 - sin2_t).sqrt();
    let rs = (cos_i - eta_ti * cos_t) / (cos_i + eta_ti * cos_t);
    let rp = (eta_ti * cos_i - cos_t) / (eta_ti * cos_i + cos_t);
    (0.5 * (rs * rs + rp * rp), cos_t)
}

fn reflect(w: Vec3, h: Vec3) -> Vec3 {
    2.0 * w.dot(h) * h - w
}

fn cosine_hemisphere((u1, u2): (f32, f32)) -> Vec3 {
    let r = u1.sqrt();
    let phi = 2.0 * PI * u2;
    Vec3::new(r * phi.cos(), r * phi.sin(), (1.0 - u1).max(0.0).sqrt())
}

/// GGX normal distribution D(h).
fn ggx_d(h: Vec3, alpha: f32) -> f32 {
    if h.z <= 0.0 {
        return 0.0;
    }
    let a2 = alpha * alpha;
    let t = h.z * h.z * (a2 - 1.0) + 1.0;
    a2 / (PI * t * t)
}

/// Smith G1 for GGX, zero where the microfacet is back-facing to v.
fn smith_g1(v: Vec3, h: Vec3, alpha: f32) -> f32 {
    if v.dot(h) * v.z <= 0.0 {
        return 0.0;
    }
    let cos2 = v.z * v.z;
    let tan2 = ((1.0 - cos2) / cos2).max(0.0);
    2.0 / (1.0 + (1.0 + alpha * alpha * tan2).sqrt())
}

/// Heitz 2018, "Sampling the GGX Distribution of Visible Normals".
fn sample_ggx_visible_normal(wo: Vec3, alpha: f32, (u1, u2): (f32, f32)) -> Vec3 {
    let vh = Vec3::new(alpha * wo.x, alpha * wo.y, wo.z).normalize();
    let lensq = vh.x * vh.x + vh.y * vh.y;
    let t1 = if lensq > 0.0 {
        Vec3::new(-vh.y, vh.x, 0.0) / lensq.sqrt()
    } else {
        Vec3::X
    };
    let t2 = vh.cross(t1);
    let r = u1.sqrt();
    let phi = 2.0 * PI * u2;
    let p1 = r * phi.cos();
    let s = 0.5 * (1.0 + vh.z);
    let p2 = (1.0 - s) * (1.0 - p1 * p1).max(0.0).sqrt() + s * r * phi.sin();
    let nh = p1 * t1 + p2 * t2 + (1.0 - p1 * p1 - p2 * p2).max(0.0).sqrt() * vh;
    Vec3::new(alpha * nh.x, alpha * nh.y, nh.z.max(1e-6)).normalize()
}

/// An orthonormal frame around a unit normal (Duff et al. 2017).
#[derive(Debug, Clone, Copy)]
pub struct Frame {
    pub s: Vec3,
    pub t: Vec3,
    pub n: Vec3,
}

impl Frame {
    pub fn new(n: Vec3) -> Frame {
        let sign = 1.0f32.copysign(n.z);
        let a = -1.0 / (sign + n.z);
        let b = n.x * n.y * a;
        Frame {
            s: Vec3::new(1.0 + sign * n.x * n.x * a, sign * b, -sign * n.x),
            t: Vec3::new(b, sign + n.y * n.y * a, -n.y),
            n,
        }
    }

    pub fn to_local(&self, v: Vec3) -> Vec3 {
        Vec3::new(v.dot(self.s), v.dot(self.t), v.dot(self.n))
    }

    pub fn to_world(&self, v: Vec3) -> Vec3 {
        v.x * self.s + v.y * self.t + v.z * self.n
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sampler::SampleStream;

    /// Monte Carlo estimate of the directional albedo ∫ f cos dωi by sampling.
    fn albedo_by_sampling(b: &Bsdf, wo: Vec3, n: usize) -> Vec3 {
        let mut s = SampleStream::new(1, 2, 3);
        let mut sum = Vec3::ZERO;
        for _ in 0..n {
            let u0 = s.uniform();
            if let Some(x) = b.sample(wo, u0, s.uniform2()) {
                sum += x.weight;
            }
        }
        sum / n as f32
    }

    /// The same integral by uniform hemisphere sampling of `eval`.
    fn albedo_by_eval(b: &Bsdf, wo: Vec3, n: usize) -> Vec3 {
        let mut s = SampleStream::new(4, 5, 6);
        let mut sum = Vec3::ZERO;
        for _ in 0..n {
            let (u1, u2) = s.uniform2();
            let z = u1;
            let r = (1.0 - z * z).max(0.0).sqrt();
            let wi = Vec3::new(r * (2.0 * PI * u2).cos(), r * (2.0 * PI * u2).sin(), z);
            sum += b.eval(wo, wi).0 * wi.z * (2.0 * PI);
        }
        sum / n as f32
    }

    #[test]
    fn sampling_weights_agree_with_eval_for_rough_surfaces() {
        let wo = Vec3::new(0.5, 0.1, 0.8).normalize();
        for b in [
            Bsdf::Diffuse {
                albedo: Vec3::new(0.8, 0.5, 0.2),
            },
            Bsdf::Conductor {
                ks: Vec3::ONE,
                alpha: 0.3,
            },
            Bsdf::Conductor {
                ks: Vec3::ONE,
                alpha: 0.8,
            },
        ] {
            let a = albedo_by_sampling(&b, wo, 200_000);
            let e = albedo_by_eval(&b, wo, 400_000);
            assert!(
                (a - e).abs().max_element() < 0.02,
                "{b:?}: sampled {a}, evaluated {e}"
            );
        }
    }

    #[test]
    fn sampled_pdf_matches_eval_pdf() {
        let wo = Vec3::new(-0.3, 0.4, 0.7).normalize();
        let b = Bsdf::Conductor {
            ks: Vec3::ONE,
            alpha: 0.4,
        };
        let mut s = SampleStream::new(7, 0, 0);
        for _ in 0..1000 {
            let u0 = s.uniform();
            if let Some(x) = b.sample(wo, u0, s.uniform2()) {
                let (_, pdf) = b.eval(wo, x.wi);
                assert!((pdf - x.pdf).abs() <= 1e-3 * pdf.max(1.0));
            }
        }
    }

    /// ∫ pdf over the upper hemisphere equals the share of samples that land there.
    #[test]
    fn pdfs_integrate_to_the_share_of_valid_samples() {
        let wo = Vec3::new(0.6, 0.0, 0.8);
        for b in [
            Bsdf::Diffuse { albedo: Vec3::ONE },
            Bsdf::Conductor {
                ks: Vec3::ONE,
                alpha: 0.5,
            },
        ] {
            let mut s = SampleStream::new(8, 0, 0);
            let n = 400_000;
            let mut sum = 0.0;
            for _ in 0..n {
                let (u1, u2) = s.uniform2();
                let r = (1.0 - u1 * u1).sqrt();
                let wi = Vec3::new(r * (2.0 * PI * u2).cos(), r * (2.0 * PI * u2).sin(), u1);
                sum += b.eval(wo, wi).1 * 2.0 * PI;
            }
            let integral = sum / n as f32;
            let valid = (0..n).filter(|_| {
                let u0 = s.uniform();
                b.sample(wo, u0, s.uniform2()).is_some()
            });
            let share = valid.count() as f32 / n as f32;
            assert!(
                (integral - share).abs() < 0.01,
                "{b:?}: ∫pdf = {integral}, valid share {share}"
            );
        }
    }

    #[test]
    fn fresnel_known_values() {
        // Normal incidence, glass: ((1.5 − 1)/(1.5 + 1))² = 0.04.
        assert!((fresnel_dielectric(1.0, 1.5).0 - 0.04).abs() < 1e-6);
        // Total internal reflection leaving glass at 60°.
        assert_eq!(fresnel_dielectric(0.5, 1.0 / 1.5).0, 1.0);
        // Grazing incidence reflects everything.
        assert!(fresnel_dielectric(0.0, 1.33).0 > 0.999);
    }

    #[test]
    fn refraction_obeys_snell() {
        let b = Bsdf::Dielectric { eta: 1.5 };
        let wo = Vec3::new(0.6, 0.0, 0.8);
        // u_lobe = 1 forces refraction.
        let x = b.sample(wo, 1.0, (0.0, 0.0)).unwrap();
        assert!(x.wi.z < 0.0);
        let sin_t = (1.0 - x.wi.z * x.wi.z).sqrt();
        assert!((0.6 - 1.5 * sin_t).abs() < 1e-5);
        assert!((x.weight.x - 1.0 / 2.25).abs() < 1e-6);
    }

    #[test]
    fn frame_is_orthonormal() {
        for n in [Vec3::Z, -Vec3::Z, Vec3::new(0.3, -0.4, 0.866).normalize()] {
            let f = Frame::new(n);
            assert!(
                f.s.dot(f.t).abs() < 1e-6 && f.s.dot(n).abs() < 1e-6 && f.t.dot(n).abs() < 1e-6
            );
            let v = Vec3::new(0.1, 0.2, 0.3);
            assert!((f.to_world(f.to_local(v)) - v).length() < 1e-6);
        }
    }
}
