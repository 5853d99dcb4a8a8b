//! Procedural triangle meshes: quads, boxes, spheres, star-shaped displaced spheres and a
//! closed water volume with a heightfield top.
//!
//! Every primitive fixes its own winding: a triangle's counter-clockwise order (seen from
//! outside) gives the geometric normal the tracer uses for one-sided lights and for
//! telling the inside of a dielectric from its outside.

use std::collections::BTreeMap;

use crate::math::{V3, sin_cos, v3};

/// An indexed triangle mesh. `normals` and `uvs` are either empty or hold one entry per
/// position, so one index addresses all of a vertex's attributes.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Mesh {
    pub positions: Vec<V3>,
    pub normals: Vec<V3>,
    pub uvs: Vec<[f64; 2]>,
    pub triangles: Vec<[u32; 3]>,
}

impl Mesh {
    /// The triangle's unnormalised geometric normal (twice its area), from its CCW order.
    pub fn face_normal(&self, t: [u32; 3]) -> V3 {
        let [a, b, c] = t.map(|i| self.positions[i as usize]);
        (b - a).cross(c - a)
    }

    /// Adds `other`'s vertices and triangles. Both meshes must carry the same attributes,
    /// or the per-vertex attribute arrays would stop lining up with the positions.
    pub fn append(&mut self, other: &Mesh) {
        if !self.positions.is_empty() && !other.positions.is_empty() {
            assert_eq!(self.normals.is_empty(), other.normals.is_empty(), "normals");
            assert_eq!(self.uvs.is_empty(), other.uvs.is_empty(), "uvs");
        }
        let base = self.positions.len() as u32;
        self.positions.extend_from_slice(&other.positions);
        self.normals.extend_from_slice(&other.normals);
        self.uvs.extend_from_slice(&other.uvs);
        self.triangles
            .extend(other.triangles.iter().map(|t| t.map(|i| i + base)));
        assert!(self.normals.is_empty() || self.normals.len() == self.positions.len());
        assert!(self.uvs.is_empty() || self.uvs.len() == self.positions.len());
    }

    /// Replaces the normals with area-weighted averages of the adjacent face normals: the
    /// usual smooth shading for meshes without an analytic normal.
    pub fn compute_smooth_normals(&mut self) {
        let mut acc = vec![v3(0.0, 0.0, 0.0); self.positions.len()];
        for &t in &self.triangles {
            let n = self.face_normal(t);
            for i in t {
                acc[i as usize] = acc[i as usize] + n;
            }
        }
        self.normals = acc.into_iter().map(V3::normalized).collect();
    }

    /// Axis-aligned bounds `(min, max)` of the positions.
    #[cfg(test)]
    pub fn bounds(&self) -> (V3, V3) {
        let inf = f64::INFINITY;
        self.positions
            .iter()
            .fold((v3(inf, inf, inf), v3(-inf, -inf, -inf)), |(lo, hi), p| {
                (
                    v3(lo.x.min(p.x), lo.y.min(p.y), lo.z.min(p.z)),
                    v3(hi.x.max(p.x), hi.y.max(p.y), hi.z.max(p.z)),
                )
            })
    }
}

/// A planar (or nearly planar) quad with corners in boundary order, as two triangles
/// wound so that the normal points to the same side as `facing`. Measured data such as
/// the Cornell box lists corners in either order; orienting by intent avoids mistakes.
pub fn quad(corners: [V3; 4], facing: V3) -> Mesh {
    quad_with_uvs(corners, None, facing)
}

/// [`quad`] with a texture coordinate per corner.
pub fn quad_with_uvs(mut corners: [V3; 4], uvs: Option<[[f64; 2]; 4]>, facing: V3) -> Mesh {
    let mut uvs = uvs;
    let [a, b, c, d] = corners;
    // Both diagonals' cross product: the quad's normal even if it is slightly non-planar.
    let n = (c - a).cross(d - b);
    if n.dot(facing) < 0.0 {
        corners.reverse();
        if let Some(uv) = uvs.as_mut() {
            uv.reverse();
        }
    }
    Mesh {
        positions: corners.to_vec(),
        normals: Vec::new(),
        uvs: uvs.map(|u| u.to_vec()).unwrap_or_default(),
        triangles: vec![[0, 1, 2], [0, 2, 3]],
    }
}

/// A `width` × `height` rectangle centred at `centre` whose front faces along `normal`:
/// used for area lights aimed at a point.
pub fn rect_facing(centre: V3, normal: V3, width: f64, height: f64) -> Mesh {
    let n = normal.normalized();
    // Any reference axis not parallel to n gives the rectangle's in-plane frame.
    let reference = if n.y.abs() < 0.9 {
        v3(0.0, 1.0, 0.0)
    } else {
        v3(0.0, 0.0, 1.0)
    };
    let s = reference.cross(n).normalized();
    let t = n.cross(s);
    let (hs, ht) = (s * (0.5 * width), t * (0.5 * height));
    quad(
        [
            centre - hs - ht,
            centre + hs - ht,
            centre + hs + ht,
            centre - hs + ht,
        ],
        n,
    )
}

/// A closed axis-aligned box with outward normals (12 triangles, no shading normals).
pub fn aabb_box(lo: V3, hi: V3) -> Mesh {
    let mut m = Mesh::default();
    let c = |x: bool, y: bool, z: bool| {
        v3(
            if x { hi.x } else { lo.x },
            if y { hi.y } else { lo.y },
            if z { hi.z } else { lo.z },
        )
    };
    let (f, t) = (false, true);
    let faces = [
        (
            [c(f, f, f), c(f, t, f), c(f, t, t), c(f, f, t)],
            v3(-1.0, 0.0, 0.0),
        ),
        (
            [c(t, f, f), c(t, t, f), c(t, t, t), c(t, f, t)],
            v3(1.0, 0.0, 0.0),
        ),
        (
            [c(f, f, f), c(t, f, f), c(t, f, t), c(f, f, t)],
            v3(0.0, -1.0, 0.0),
        ),
        (
            [c(f, t, f), c(t, t, f), c(t, t, t), c(f, t, t)],
            v3(0.0, 1.0, 0.0),
        ),
        (
            [c(f, f, f), c(t, f, f), c(t, t, f), c(f, t, f)],
            v3(0.0, 0.0, -1.0),
        ),
        (
            [c(f, f, t), c(t, f, t), c(t, t, t), c(f, t, t)],
            v3(0.0, 0.0, 1.0),
        ),
    ];
    for (corners, facing) in faces {
        m.append(&quad(corners, facing));
    }
    weld(&m)
}

/// Merges vertices with bit-identical attributes, so that separately built faces share
/// their corners and the mesh is closed by index, not just by position.
pub fn weld(m: &Mesh) -> Mesh {
    let key = |i: usize| {
        let p = m.positions[i];
        let n = m.normals.get(i).copied().unwrap_or(v3(0.0, 0.0, 0.0));
        let uv = m.uvs.get(i).copied().unwrap_or([0.0, 0.0]);
        [p.x, p.y, p.z, n.x, n.y, n.z, uv[0], uv[1]].map(f64::to_bits)
    };
    let mut index = BTreeMap::new();
    let mut out = Mesh::default();
    let mut remap = Vec::with_capacity(m.positions.len());
    for i in 0..m.positions.len() {
        let next = out.positions.len() as u32;
        let j = *index.entry(key(i)).or_insert_with(|| {
            out.positions.push(m.positions[i]);
            if let Some(&n) = m.normals.get(i) {
                out.normals.push(n);
            }
            if let Some(&uv) = m.uvs.get(i) {
                out.uvs.push(uv);
            }
            next
        });
        remap.push(j);
    }
    out.triangles = m
        .triangles
        .iter()
        .map(|t| t.map(|i| remap[i as usize]))
        .collect();
    out
}

/// The unit sphere as a subdivided octahedron: the lattice points `|x|+|y|+|z| = n`
/// projected outward, `8 n²` triangles, closed, outward CCW, normals = positions.
///
/// Integer lattice coordinates make shared edges between the eight faces exact, so the
/// mesh is watertight by construction (a dielectric needs that), and the triangle count
/// can be chosen more finely than an icosphere's powers of four.
pub fn octasphere(n: u32) -> Mesh {
    assert!(n >= 1);
    let n = n as i64;
    let mut index: BTreeMap<(i64, i64, i64), u32> = BTreeMap::new();
    let mut m = Mesh::default();
    let mut vertex = |m: &mut Mesh, p: (i64, i64, i64)| -> u32 {
        *index.entry(p).or_insert_with(|| {
            let d = v3(p.0 as f64, p.1 as f64, p.2 as f64).normalized();
            m.positions.push(d);
            m.normals.push(d);
            (m.positions.len() - 1) as u32
        })
    };
    for octant in 0..8 {
        let (sx, sy, sz) = (
            if octant & 1 == 0 { 1 } else { -1 },
            if octant & 2 == 0 { 1 } else { -1 },
            if octant & 4 == 0 { 1 } else { -1 },
        );
        let lattice = |a: i64, b: i64| (sx * a, sy * b, sz * (n - a - b));
        for a in 0..n {
            for b in 0..n - a {
                let mut tris = vec![[lattice(a, b), lattice(a + 1, b), lattice(a, b + 1)]];
                if a + b < n - 1 {
                    tris.push([lattice(a + 1, b), lattice(a + 1, b + 1), lattice(a, b + 1)]);
                }
                for tri in tris {
                    let mut t = tri.map(|p| vertex(&mut m, p));
                    // The octant's sign flips mirror the lattice; restore outward CCW.
                    let centroid = t
                        .iter()
                        .fold(v3(0.0, 0.0, 0.0), |s, &i| s + m.positions[i as usize]);
                    if m.face_normal(t).dot(centroid) < 0.0 {
                        t.swap(1, 2);
                    }
                    m.triangles.push(t);
                }
            }
        }
    }
    m
}

/// A sphere of `radius` at `centre` with analytic smooth normals (see [`octasphere`]).
pub fn sphere(centre: V3, radius: f64, n: u32) -> Mesh {
    let mut m = octasphere(n);
    for p in &mut m.positions {
        *p = centre + *p * radius;
    }
    m
}

/// A star-shaped closed surface around `centre`: every direction `d` of an octasphere is
/// first remapped by `warp` (to spend more vertices where detail is), then pushed out to
/// `centre + radius(d) · d`. Normals are averaged from the faces, because the radius
/// function has no analytic gradient. The winding stays outward as long as `radius` does
/// not fold the surface over itself.
pub fn star_surface(
    n: u32,
    centre: V3,
    warp: impl Fn(V3) -> V3,
    radius: impl Fn(V3) -> f64,
) -> Mesh {
    let mut m = octasphere(n);
    for p in &mut m.positions {
        let d = warp(*p).normalized();
        *p = centre + d * radius(d);
    }
    m.compute_smooth_normals();
    m
}

/// Rotates a unit direction's angle θ from `axis` to θ − a·sin θ, which keeps both poles
/// and compresses directions toward `axis`: the vertex density near `axis` grows by
/// 1/(1 − a)², near −`axis` it shrinks by 1/(1 + a)².
pub fn polar_warp(axis: V3, a: f64) -> impl Fn(V3) -> V3 {
    let axis = axis.normalized();
    move |d: V3| {
        let cos_t = d.dot(axis);
        let perp = d - axis * cos_t;
        let sin_t = perp.length();
        if sin_t == 0.0 {
            return d;
        }
        // θ from its sine and cosine without atan2 (not exactly specified across
        // platforms): rotate by −a·sin θ in the (perp, axis) plane instead.
        let (s, c) = sin_cos(-a * sin_t);
        let new_sin = sin_t * c + cos_t * s;
        let new_cos = cos_t * c - sin_t * s;
        axis * new_cos + perp * (new_sin / sin_t)
    }
}

/// A closed box-shaped volume over `[x0, x1] × [z0, z1]` whose bottom is the plane
/// `y = bottom` and whose top is the heightfield `y = height(x, z)` sampled on a
/// `cells × cells` grid; outward CCW normals everywhere.
///
/// The top carries smooth normals (so refraction through the ripples is smooth); sides
/// and bottom carry their flat normals on their own copies of the boundary vertices, since
/// one OBJ object must give every face a `vn` or none. Positions are copied, not
/// recomputed, so the copies are bit-identical and the volume is watertight once welded
/// by position. The bottom is a fan around its centre over every boundary vertex, so no
/// edge ends in the middle of another (no T-junctions).
pub fn heightfield_volume(
    (x0, x1): (f64, f64),
    (z0, z1): (f64, f64),
    bottom: f64,
    cells: usize,
    height: impl Fn(f64, f64) -> f64,
) -> Mesh {
    let k = cells;
    let xs: Vec<f64> = (0..=k)
        .map(|i| x0 + (x1 - x0) * i as f64 / k as f64)
        .collect();
    let zs: Vec<f64> = (0..=k)
        .map(|j| z0 + (z1 - z0) * j as f64 / k as f64)
        .collect();
    let grid = |i: usize, j: usize| (j * (k + 1) + i) as u32;

    let mut top = Mesh::default();
    for &z in &zs {
        for &x in &xs {
            top.positions.push(v3(x, height(x, z), z));
        }
    }
    for j in 0..k {
        for i in 0..k {
            let (a, b, c, d) = (
                grid(i, j),
                grid(i + 1, j),
                grid(i + 1, j + 1),
                grid(i, j + 1),
            );
            // With x to the right and z up the page, (a, d, c) turns counter-clockwise
            // when seen from +y, so the normal points up (out of the water).
            top.triangles.push([a, d, c]);
            top.triangles.push([a, c, b]);
        }
    }
    top.compute_smooth_normals();

    // The boundary loop of the top grid (its direction does not matter: every side quad
    // is oriented by its outward normal and every bottom triangle to face down).
    let mut ring: Vec<(usize, usize)> = Vec::with_capacity(4 * k);
    ring.extend((0..k).map(|i| (i, 0)));
    ring.extend((0..k).map(|j| (k, j)));
    ring.extend((0..k).map(|i| (k - i, k)));
    ring.extend((0..k).map(|j| (0, k - j)));
    let top_at = |(i, j): (usize, usize)| top.positions[grid(i, j) as usize];
    let bottom_at = |(i, j): (usize, usize)| v3(xs[i], bottom, zs[j]);

    let mut volume = top.clone();
    let centre = v3(0.5 * (x0 + x1), bottom, 0.5 * (z0 + z1));
    for s in 0..ring.len() {
        let (p, q) = (ring[s], ring[(s + 1) % ring.len()]);
        let corners = [top_at(p), top_at(q), bottom_at(q), bottom_at(p)];
        let mid = (bottom_at(p) + bottom_at(q)) * 0.5;
        let outward = v3(mid.x - centre.x, 0.0, mid.z - centre.z);
        // Snap the outward direction to the side's axis: the sides are exact planes.
        let n = if p.0 == q.0 {
            v3(outward.x.signum(), 0.0, 0.0)
        } else {
            v3(0.0, 0.0, outward.z.signum())
        };
        let mut side = quad(corners, n);
        side.normals = vec![n; 4];
        volume.append(&side);
    }
    let mut base = Mesh {
        positions: vec![centre],
        normals: vec![v3(0.0, -1.0, 0.0)],
        ..Mesh::default()
    };
    for &p in &ring {
        base.positions.push(bottom_at(p));
        base.normals.push(v3(0.0, -1.0, 0.0));
    }
    for s in 0..ring.len() {
        let (a, b) = (1 + s as u32, 1 + ((s + 1) % ring.len()) as u32);
        let mut t = [0, a, b];
        if base.face_normal(t).y > 0.0 {
            t.swap(1, 2);
        }
        base.triangles.push(t);
    }
    volume.append(&base);
    volume
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// Whether every edge, with vertices identified by exact position, is used once in
    /// each direction: the mesh is closed and consistently wound.
    pub(crate) fn is_closed_and_consistent(m: &Mesh) -> bool {
        let key = |i: u32| {
            let p = m.positions[i as usize];
            [p.x, p.y, p.z].map(f64::to_bits)
        };
        let mut edges: BTreeMap<_, i32> = BTreeMap::new();
        for t in &m.triangles {
            for e in 0..3 {
                let (a, b) = (key(t[e]), key(t[(e + 1) % 3]));
                assert_ne!(a, b, "degenerate edge");
                *edges.entry((a, b)).or_default() += 1;
            }
        }
        edges
            .iter()
            .all(|(&(a, b), &count)| count == 1 && edges.get(&(b, a)) == Some(&1))
    }

    /// The signed volume enclosed (positive for outward winding), by the divergence
    /// theorem over the triangles.
    pub(crate) fn signed_volume(m: &Mesh) -> f64 {
        m.triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| m.positions[i as usize]);
                a.dot(b.cross(c)) / 6.0
            })
            .sum()
    }

    #[test]
    fn octasphere_is_closed_outward_and_unit() {
        for n in [1, 2, 5, 16] {
            let m = octasphere(n);
            assert_eq!(m.triangles.len(), 8 * (n * n) as usize);
            assert_eq!(m.positions.len(), 4 * (n * n) as usize + 2);
            assert!(is_closed_and_consistent(&m));
            for &t in &m.triangles {
                let c = t
                    .iter()
                    .fold(v3(0.0, 0.0, 0.0), |s, &i| s + m.positions[i as usize]);
                assert!(m.face_normal(t).dot(c) > 0.0, "inward triangle");
            }
            for (p, nrm) in m.positions.iter().zip(&m.normals) {
                assert!((p.length() - 1.0).abs() < 1e-12 && p == nrm);
            }
        }
        // A fine octasphere's volume approaches the ball's 4π/3.
        let v = signed_volume(&octasphere(32));
        assert!(
            (v - 4.0 * std::f64::consts::PI / 3.0).abs() < 0.02,
            "volume {v}"
        );
    }

    #[test]
    fn sphere_is_placed_and_scaled() {
        let m = sphere(v3(1.0, 2.0, 3.0), 0.5, 8);
        let (lo, hi) = m.bounds();
        assert!((lo.x - 0.5).abs() < 1e-12 && (hi.y - 2.5).abs() < 1e-12);
        assert!(is_closed_and_consistent(&m));
    }

    #[test]
    fn quad_follows_the_requested_facing() {
        let corners = [
            v3(0.0, 0.0, 0.0),
            v3(1.0, 0.0, 0.0),
            v3(1.0, 0.0, 1.0),
            v3(0.0, 0.0, 1.0),
        ];
        for facing in [v3(0.0, 1.0, 0.0), v3(0.0, -1.0, 0.0)] {
            let m = quad(corners, facing);
            for &t in &m.triangles {
                assert!(m.face_normal(t).dot(facing) > 0.0);
            }
        }
    }

    #[test]
    fn rect_facing_points_its_normal_and_has_the_size() {
        let n = v3(1.0, -2.0, 0.5);
        let m = rect_facing(v3(3.0, 4.0, 5.0), n, 2.0, 0.5);
        let area: f64 = m
            .triangles
            .iter()
            .map(|&t| 0.5 * m.face_normal(t).length())
            .sum();
        assert!((area - 1.0).abs() < 1e-12);
        for &t in &m.triangles {
            let f = m.face_normal(t).normalized();
            assert!((f.dot(n.normalized()) - 1.0).abs() < 1e-12);
        }
    }

    #[test]
    fn box_is_closed_with_outward_normals() {
        let m = aabb_box(v3(-1.0, 0.0, 2.0), v3(3.0, 0.5, 2.25));
        assert_eq!((m.positions.len(), m.triangles.len()), (8, 12));
        assert!(is_closed_and_consistent(&m));
        assert!((signed_volume(&m) - 4.0 * 0.5 * 0.25).abs() < 1e-12);
    }

    #[test]
    fn heightfield_volume_is_closed_with_outward_normals() {
        let h = |x: f64, z: f64| 1.0 + 0.1 * sin_cos(3.0 * x).0 * sin_cos(2.0 * z).1;
        let m = heightfield_volume((0.0, 2.0), (-1.0, 1.0), 0.0, 24, h);
        assert!(is_closed_and_consistent(&m));
        assert_eq!(m.normals.len(), m.positions.len());
        let v = signed_volume(&m);
        assert!((v - 4.0).abs() < 0.05, "volume {v}");
        // The top's shading normals point up, out of the volume.
        assert!(m.normals[..25 * 25].iter().all(|n| n.y > 0.9));
    }

    #[test]
    fn star_surface_with_constant_radius_is_a_sphere() {
        let m = star_surface(
            10,
            v3(0.0, 1.0, 0.0),
            polar_warp(v3(0.0, 1.0, 0.0), 0.5),
            |_| 2.0,
        );
        assert!(is_closed_and_consistent(&m));
        for p in &m.positions {
            assert!(((*p - v3(0.0, 1.0, 0.0)).length() - 2.0).abs() < 1e-12);
        }
        for &t in &m.triangles {
            let c = t
                .iter()
                .fold(v3(0.0, -3.0, 0.0), |s, &i| s + m.positions[i as usize]);
            assert!(m.face_normal(t).dot(c) > 0.0, "inward triangle");
        }
    }

    #[test]
    fn polar_warp_keeps_unit_length_and_poles() {
        let w = polar_warp(v3(0.0, 2.0, 0.0), 0.5);
        assert_eq!(w(v3(0.0, 1.0, 0.0)), v3(0.0, 1.0, 0.0));
        let d = w(v3(1.0, 0.0, 0.0));
        assert!((d.length() - 1.0).abs() < 1e-12);
        // The equator moves up by a = 0.5 rad.
        assert!((d.y - 0.5f64.sin()).abs() < 1e-12);
        let d = w(v3(0.0, -0.6, 0.8));
        assert!((d.length() - 1.0).abs() < 1e-12 && d.z > 0.0 && d.y > -0.6);
    }
}
