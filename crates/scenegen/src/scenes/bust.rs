//! The water scene's clay bust: signed distance functions of its torso and head, and
//! the closed star-shaped meshes found on their zero level.

use crate::math::{V3, fbm, v3};
use crate::mesh::{Mesh, polar_warp, star_surface};

fn ellipsoid(p: V3, c: V3, r: V3) -> f64 {
    // Inigo Quilez's ellipsoid distance approximation k0·(k0 − 1)/k1: exact on the
    // surface and close to the true distance near it, which is all the root search needs.
    let q = p - c;
    let k0 = v3(q.x / r.x, q.y / r.y, q.z / r.z).length();
    let k1 = v3(q.x / (r.x * r.x), q.y / (r.y * r.y), q.z / (r.z * r.z)).length();
    if k1 == 0.0 {
        -r.x.min(r.y).min(r.z)
    } else {
        k0 * (k0 - 1.0) / k1
    }
}

fn ball(p: V3, c: V3, r: f64) -> f64 {
    (p - c).length() - r
}

/// Polynomial smooth minimum: a union whose crease is rounded over a width of about `k`.
fn smin(a: f64, b: f64, k: f64) -> f64 {
    let h = (0.5 + 0.5 * (b - a) / k).clamp(0.0, 1.0);
    b + (a - b) * h - k * h * (1.0 - h)
}

/// Smooth subtraction of the solid with distance `b` from the solid with distance `a`.
fn ssub(a: f64, b: f64, k: f64) -> f64 {
    -smin(-a, b, k)
}

/// Fine clay texture: displacement (positive = outward) applied to both bust parts, so
/// their surfaces agree where they overlap in the neck.
fn skin(p: V3) -> f64 {
    0.8 * fbm(p * (1.0 / 14.0))
}

/// The neck, shared by both bust parts; `inset` shrinks it (see [`torso_sdf`]).
fn neck(p: V3, inset: f64) -> f64 {
    ellipsoid(p, v3(0.0, 178.0, 6.0), v3(35.0 - inset, 58.0, 36.0 - inset))
}

/// The approximate signed distance to the bust's torso, in bust-local coordinates (base
/// at y = −1 just under the floor, face toward −z). It includes a slightly thinner neck
/// stump up to y = 200 with a smooth fillet, so the head part's neck, which reaches down
/// into the torso, emerges from it without a visible crease.
fn torso_sdf(p: V3) -> f64 {
    let mirror = v3(p.x.abs(), p.y, p.z);
    let mut d = ellipsoid(p, v3(0.0, 30.0, 0.0), v3(125.0, 125.0, 68.0));
    d = smin(d, ball(mirror, v3(92.0, 112.0, 2.0), 42.0), 30.0);
    d = smin(
        d,
        ellipsoid(mirror, v3(38.0, 95.0, -42.0), v3(40.0, 30.0, 25.0)),
        15.0,
    );
    d = smin(d, neck(p, 4.0).max(p.y - 200.0), 22.0);
    (d - skin(p)).max(-1.0 - p.y)
}

/// The approximate signed distance to the bust's head and neck (the neck cut off at
/// y = 140, inside the torso). Face toward −z, top of the head near y = 325.
fn head_sdf(p: V3) -> f64 {
    let mirror = v3(p.x.abs(), p.y, p.z);
    let mut d = ellipsoid(p, v3(0.0, 252.0, 4.0), v3(51.0, 64.0, 58.0));
    d = smin(
        d,
        ellipsoid(p, v3(0.0, 266.0, 14.0), v3(54.0, 56.0, 58.0)),
        10.0,
    );
    d = smin(
        d,
        ellipsoid(p, v3(0.0, 218.0, -22.0), v3(38.0, 30.0, 34.0)),
        12.0,
    );
    d = smin(
        d,
        ellipsoid(p, v3(0.0, 204.0, -44.0), v3(16.0, 12.0, 12.0)),
        8.0,
    );
    d = smin(
        d,
        ellipsoid(mirror, v3(27.0, 234.0, -36.0), v3(17.0, 13.0, 10.0)),
        12.0,
    );
    d = smin(
        d,
        ellipsoid(p, v3(0.0, 266.0, -48.0), v3(36.0, 8.0, 12.0)),
        8.0,
    );
    // Eye sockets carved under the brow, with eyeballs set back inside them.
    d = ssub(d, ball(mirror, v3(20.0, 255.0, -57.0), 13.0), 5.0);
    d = smin(d, ball(mirror, v3(20.0, 253.0, -38.0), 10.0), 2.0);
    d = smin(
        d,
        ellipsoid(p, v3(0.0, 243.0, -58.0), v3(8.0, 18.0, 11.0)),
        5.0,
    );
    d = smin(d, ball(p, v3(0.0, 232.0, -66.0), 7.0), 4.0);
    d = smin(
        d,
        ellipsoid(p, v3(0.0, 216.0, -55.0), v3(15.0, 5.0, 7.0)),
        4.0,
    );
    d = smin(
        d,
        ellipsoid(mirror, v3(52.0, 247.0, 10.0), v3(7.0, 17.0, 11.0)),
        4.0,
    );
    d = smin(d, neck(p, 0.0), 14.0);
    // Coarser wavy "hair" on the top and back of the head; the weights ramp in over
    // 20–30 units so the displacement stays smooth.
    let hair_w = ((p.y - 258.0) / 20.0).clamp(0.0, 1.0) * ((p.z + 30.0) / 30.0).clamp(0.0, 1.0);
    let hair = 2.6 * hair_w * fbm(v3(p.x / 6.0, p.y / 11.0, p.z / 6.0));
    (d - skin(p) - hair).max(140.0 - p.y)
}

/// A star-shaped surface of `sdf` around `centre`: for each (warped) direction the
/// outermost crossing, found by stepping in from 420 units out and bisecting.
fn star_of_sdf(sdf: impl Fn(V3) -> f64, centre: V3, warp: impl Fn(V3) -> V3, n: u32) -> Mesh {
    let radius = |d: V3| {
        let f = |t: f64| sdf(centre + d * t);
        let mut outside = 420.0;
        assert!(f(outside) > 0.0);
        let inside = loop {
            // Half the distance bound: the noise makes the field steeper than 1.
            let t = outside - (0.5 * f(outside)).max(0.5);
            if t <= 0.0 {
                break 0.0;
            }
            if f(t) <= 0.0 {
                break t;
            }
            outside = t;
        };
        let (mut lo, mut hi) = (inside, outside);
        for _ in 0..40 {
            let mid = 0.5 * (lo + hi);
            if f(mid) <= 0.0 { lo = mid } else { hi = mid }
        }
        0.5 * (lo + hi)
    };
    star_surface(n, centre, warp, radius)
}

/// The clay bust standing at `origin` and facing −z, as two overlapping closed star
/// surfaces: one star-shaped surface cannot cover both the shoulders and the neck
/// without long grazing triangles, so the torso is seen from the chest and the head from
/// its own centre (with directions concentrated on the face).
pub(super) fn bust(origin: V3) -> Vec<(&'static str, Mesh)> {
    let torso = star_of_sdf(torso_sdf, v3(0.0, 70.0, 0.0), |d| d, 26);
    let head = star_of_sdf(
        head_sdf,
        v3(0.0, 245.0, 0.0),
        polar_warp(v3(0.0, 0.3, -1.0), 0.4),
        36,
    );
    [("bust_torso", torso), ("bust_head", head)]
        .into_iter()
        .map(|(name, mut m)| {
            for p in &mut m.positions {
                *p = *p + origin;
            }
            (name, m)
        })
        .collect()
}
