//! A bounding volume hierarchy over triangles: closest points and the fast
//! (hierarchical) generalised winding number.

use crate::{Mesh, add, cross, dot, len, scale, sub};
use rayon::prelude::*;

const LEAF_SIZE: usize = 4;
/// Barill et al.'s accuracy parameter: a node is "far" beyond β times its radius.
const BETA: f32 = 2.3;
const FOUR_PI: f32 = 4.0 * std::f32::consts::PI;

#[derive(Clone, Debug)]
struct Node {
    lo: [f32; 3],
    hi: [f32; 3],
    /// Leaf: `start..start+count` into `order`; inner: children `left` and `left + 1`... stored explicitly.
    start: u32,
    count: u32,
    left: u32,
    right: u32,
    /// Σ area-weighted normals (½ (b − a) × (c − a)) of the node's triangles.
    normal_sum: [f32; 3],
    /// Area-weighted centroid.
    centre: [f32; 3],
    /// Max distance from `centre` to the node's vertices.
    radius: f32,
}

/// A BVH over a mesh's triangles.
#[derive(Clone, Debug)]
pub struct Bvh {
    nodes: Vec<Node>,
    order: Vec<u32>,
    tris: Vec<[[f32; 3]; 3]>,
}

/// The closest point of a mesh to a query.
#[derive(Clone, Copy, Debug)]
pub struct Closest {
    pub distance: f32,
    pub point: [f32; 3],
    pub face: u32,
}

impl Bvh {
    pub fn new(mesh: &Mesh) -> Bvh {
        let tris: Vec<[[f32; 3]; 3]> = (0..mesh.faces.len()).map(|f| mesh.triangle(f)).collect();
        let mut order: Vec<u32> = (0..tris.len() as u32).collect();
        let centroids: Vec<[f32; 3]> = tris
            .iter()
            .map(|t| scale(add(add(t[0], t[1]), t[2]), 1.0 / 3.0))
            .collect();
        let mut nodes = Vec::with_capacity(2 * tris.len() / LEAF_SIZE + 1);
        if !tris.is_empty() {
            build(&mut nodes, &mut order, &tris, &centroids, 0, tris.len());
        }
        Bvh { nodes, order, tris }
    }

    pub fn is_empty(&self) -> bool {
        self.tris.is_empty()
    }

    /// The closest point on the mesh to `q` (None for an empty mesh).
    pub fn closest(&self, q: [f32; 3]) -> Option<Closest> {
        if self.nodes.is_empty() {
            return None;
        }
        let mut best = Closest {
            distance: f32::INFINITY,
            point: q,
            face: 0,
        };
        let mut best2 = f32::INFINITY;
        let mut stack: Vec<(u32, f32)> = Vec::with_capacity(64);
        stack.push((0, box_dist2(&self.nodes[0], q)));
        while let Some((ni, d2)) = stack.pop() {
            if d2 >= best2 {
                continue;
            }
            let n = &self.nodes[ni as usize];
            if n.count > 0 {
                for &t in &self.order[n.start as usize..(n.start + n.count) as usize] {
                    let c = closest_on_triangle(q, &self.tris[t as usize]);
                    let dd = dot(sub(c, q), sub(c, q));
                    if dd < best2 {
                        best2 = dd;
                        best = Closest {
                            distance: 0.0,
                            point: c,
                            face: t,
                        };
                    }
                }
            } else {
                let (l, r) = (n.left, n.right);
                let (dl, dr) = (
                    box_dist2(&self.nodes[l as usize], q),
                    box_dist2(&self.nodes[r as usize], q),
                );
                // Nearer child last, so it is popped first.
                if dl < dr {
                    stack.push((r, dr));
                    stack.push((l, dl));
                } else {
                    stack.push((l, dl));
                    stack.push((r, dr));
                }
            }
        }
        best.distance = best2.sqrt();
        Some(best)
    }

    /// The generalised winding number at `q`, hierarchically approximated.
    pub fn winding_number(&self, q: [f32; 3]) -> f32 {
        if self.nodes.is_empty() {
            return 0.0;
        }
        let mut w = 0.0f32;
        let mut stack: Vec<u32> = vec![0];
        while let Some(ni) = stack.pop() {
            let n = &self.nodes[ni as usize];
            let d = sub(n.centre, q);
            let r = len(d);
            if r > BETA * n.radius {
                // Far field: the node acts as one dipole (Barill et al. 2018, order 1).
                w += dot(n.normal_sum, d) / (FOUR_PI * r * r * r);
            } else if n.count > 0 {
                for &t in &self.order[n.start as usize..(n.start + n.count) as usize] {
                    w += solid_angle(&self.tris[t as usize], q) / FOUR_PI;
                }
            } else {
                stack.push(n.left);
                stack.push(n.right);
            }
        }
        w
    }

    /// The exact winding number (every triangle), for tests.
    pub fn winding_number_exact(&self, q: [f32; 3]) -> f32 {
        self.tris.iter().map(|t| solid_angle(t, q)).sum::<f32>() / FOUR_PI
    }
}

fn build(
    nodes: &mut Vec<Node>,
    order: &mut [u32],
    tris: &[[[f32; 3]; 3]],
    cent: &[[f32; 3]],
    start: usize,
    end: usize,
) -> u32 {
    let idx = nodes.len() as u32;
    let slice = &order[start..end];
    let mut lo = [f32::INFINITY; 3];
    let mut hi = [f32::NEG_INFINITY; 3];
    let mut nsum = [0.0f32; 3];
    let mut csum = [0.0f32; 3];
    let mut asum = 0.0f32;
    for &t in slice {
        let tri = &tris[t as usize];
        for v in tri {
            for k in 0..3 {
                lo[k] = lo[k].min(v[k]);
                hi[k] = hi[k].max(v[k]);
            }
        }
        let an = scale(cross(sub(tri[1], tri[0]), sub(tri[2], tri[0])), 0.5);
        let a = len(an);
        nsum = add(nsum, an);
        csum = add(csum, scale(cent[t as usize], a));
        asum += a;
    }
    let centre = if asum > 0.0 {
        scale(csum, 1.0 / asum)
    } else {
        scale(add(lo, hi), 0.5)
    };
    let radius = slice
        .iter()
        .flat_map(|&t| tris[t as usize].iter())
        .map(|v| len(sub(*v, centre)))
        .fold(0.0f32, f32::max);
    nodes.push(Node {
        lo,
        hi,
        start: start as u32,
        count: 0,
        left: 0,
        right: 0,
        normal_sum: nsum,
        centre,
        radius,
    });
    let n = end - start;
    if n <= LEAF_SIZE {
        nodes[idx as usize].count = n as u32;
        return idx;
    }
    // Split at the median centroid along the longest axis.
    let ext = sub(hi, lo);
    let axis = if ext[0] >= ext[1] && ext[0] >= ext[2] {
        0
    } else if ext[1] >= ext[2] {
        1
    } else {
        2
    };
    let mid = n / 2;
    order[start..end].select_nth_unstable_by(mid, |&a, &b| {
        cent[a as usize][axis].total_cmp(&cent[b as usize][axis])
    });
    let left = build(nodes, order, tris, cent, start, start + mid);
    let right = build(nodes, order, tris, cent, start + mid, end);
    nodes[idx as usize].left = left;
    nodes[idx as usize].right = right;
    idx
}

fn box_dist2(n: &Node, q: [f32; 3]) -> f32 {
    (0..3)
        .map(|k| {
            let v = (n.lo[k] - q[k]).max(0.0).max(q[k] - n.hi[k]);
            v * v
        })
        .sum()
}

/// Signed solid angle of triangle `t` seen from `q` (Van Oosterom & Strackee 1983).
fn solid_angle(t: &[[f32; 3]; 3], q: [f32; 3]) -> f32 {
    let (a, b, c) = (sub(t[0], q), sub(t[1], q), sub(t[2], q));
    let (la, lb, lc) = (len(a), len(b), len(c));
    let det = dot(a, cross(b, c));
    let den = la * lb * lc + dot(a, b) * lc + dot(b, c) * la + dot(c, a) * lb;
    2.0 * det.atan2(den)
}

/// Closest point of triangle `t` to `p` (Ericson, Real-Time Collision Detection, 5.1.5).
pub(crate) fn closest_on_triangle(p: [f32; 3], t: &[[f32; 3]; 3]) -> [f32; 3] {
    let [a, b, c] = *t;
    let ab = sub(b, a);
    let ac = sub(c, a);
    let ap = sub(p, a);
    let d1 = dot(ab, ap);
    let d2 = dot(ac, ap);
    if d1 <= 0.0 && d2 <= 0.0 {
        return a;
    }
    let bp = sub(p, b);
    let d3 = dot(ab, bp);
    let d4 = dot(ac, bp);
    if d3 >= 0.0 && d4 <= d3 {
        return b;
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let v = d1 / (d1 - d3);
        return add(a, scale(ab, v));
    }
    let cp = sub(p, c);
    let d5 = dot(ab, cp);
    let d6 = dot(ac, cp);
    if d6 >= 0.0 && d5 <= d6 {
        return c;
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let w = d2 / (d2 - d6);
        return add(a, scale(ac, w));
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return add(b, scale(sub(c, b), w));
    }
    let denom = va + vb + vc;
    if denom.abs() < 1e-30 {
        // Degenerate (zero-area) triangle: nearest of its three edges.
        let seg = |u: [f32; 3], v: [f32; 3]| {
            let e = sub(v, u);
            let h = (dot(sub(p, u), e) / dot(e, e).max(1e-30)).clamp(0.0, 1.0);
            add(u, scale(e, h))
        };
        let cands = [seg(a, b), seg(b, c), seg(c, a)];
        return *cands
            .iter()
            .min_by(|x, y| len(sub(**x, p)).total_cmp(&len(sub(**y, p))))
            .expect("three candidates");
    }
    let v = vb / denom;
    let w = vc / denom;
    add(a, add(scale(ab, v), scale(ac, w)))
}

/// The signed distance of a mesh: exact distance through the BVH, the sign from the
/// fast winding number (inside where `w > ½`).
#[derive(Clone, Debug)]
pub struct MeshDistance {
    pub bvh: Bvh,
}

impl MeshDistance {
    pub fn new(mesh: &Mesh) -> MeshDistance {
        MeshDistance {
            bvh: Bvh::new(mesh),
        }
    }

    pub fn signed_distance(&self, q: [f32; 3]) -> f32 {
        let d = self.bvh.closest(q).map_or(f32::INFINITY, |c| c.distance);
        if self.bvh.winding_number(q) > 0.5 {
            -d
        } else {
            d
        }
    }

    /// Signed distances of many points, in parallel.
    pub fn signed_distances(&self, qs: &[[f32; 3]]) -> Vec<f32> {
        qs.par_iter()
            .with_min_len(64)
            .map(|&q| self.signed_distance(q))
            .collect()
    }
}

/// The distance is exact, so 1-Lipschitz; the zero set is the mesh. (On an open mesh
/// the winding number's sign can also flip away from it; those jumps are no surface and
/// the adaptive mesher skips them.)
impl idrag_sdf::Sdf for MeshDistance {
    fn dim(&self) -> u8 {
        3
    }
    fn eval_batch(&self, points: &[[f32; 3]], out: &mut [f32]) {
        out.par_iter_mut()
            .zip(points.par_iter())
            .with_min_len(64)
            .for_each(|(o, &q)| *o = self.signed_distance(q));
    }
    fn lipschitz(&self, _extent: f32) -> idrag_sdf::Lipschitz {
        idrag_sdf::Lipschitz::Proven(1.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::marching::icosphere;

    #[test]
    fn closest_matches_brute_force_and_winding_is_one_inside() {
        let m = icosphere(3, 0.6);
        let bvh = Bvh::new(&m);
        let mut s = 12345u64;
        let mut rnd = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((s >> 33) as f32 / (1u64 << 31) as f32) * 2.0 - 1.0
        };
        for _ in 0..300 {
            let q = [rnd(), rnd(), rnd()];
            let fast = bvh.closest(q).unwrap().distance;
            let brute = (0..m.faces.len())
                .map(|f| len(sub(closest_on_triangle(q, &m.triangle(f)), q)))
                .fold(f32::INFINITY, f32::min);
            assert!((fast - brute).abs() < 1e-6, "{fast} vs {brute}");
            let w = bvh.winding_number(q);
            let exact = bvh.winding_number_exact(q);
            // First-order far field: a few per cent, plenty for the sign.
            assert!((w - exact).abs() < 0.05, "{w} vs {exact}");
            let inside = len(q) < 0.6;
            if (len(q) - 0.6).abs() > 0.02 {
                assert_eq!(w > 0.5, inside, "at {q:?}: w = {w}");
            }
        }
    }

    #[test]
    fn signed_distance_of_a_cube_is_the_exact_box_distance() {
        // The cube [-0.5, 0.5]³ as 12 triangles, outward.
        let v: Vec<[f32; 3]> = (0..8)
            .map(|i| {
                [
                    if i & 1 == 0 { -0.5 } else { 0.5 },
                    if i & 2 == 0 { -0.5 } else { 0.5 },
                    if i & 4 == 0 { -0.5 } else { 0.5 },
                ]
            })
            .collect();
        let quads = [
            [0, 2, 3, 1],
            [4, 5, 7, 6],
            [0, 1, 5, 4],
            [2, 6, 7, 3],
            [0, 4, 6, 2],
            [1, 3, 7, 5],
        ];
        let faces: Vec<[u32; 3]> = quads
            .iter()
            .flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]])
            .collect();
        let m = Mesh::new(v, faces).unwrap();
        let sd = MeshDistance::new(&m);
        let exact = |p: [f32; 3]| {
            let q: Vec<f32> = p.iter().map(|c| c.abs() - 0.5).collect();
            let out = q.iter().map(|c| c.max(0.0).powi(2)).sum::<f32>().sqrt();
            out + q.iter().copied().fold(f32::NEG_INFINITY, f32::max).min(0.0)
        };
        let mut s = 7u64;
        let mut rnd = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((s >> 33) as f32 / (1u64 << 31) as f32) * 2.0 - 1.0
        };
        for _ in 0..500 {
            let p = [rnd(), rnd(), rnd()];
            let (d, e) = (sd.signed_distance(p), exact(p));
            if e.abs() > 1e-3 {
                assert!((d - e).abs() < 1e-5, "at {p:?}: {d} vs {e}");
            }
        }
    }

    #[test]
    fn signed_distance_of_a_sphere_mesh_is_near_the_analytic_one() {
        let m = icosphere(4, 0.5);
        let sdf = MeshDistance::new(&m);
        for q in [
            [0.0, 0.0, 0.0],
            [0.3, 0.1, -0.1],
            [0.9, 0.0, 0.0],
            [0.4, 0.4, 0.4],
        ] {
            let exact = len(q) - 0.5;
            let d = sdf.signed_distance(q);
            // The icosphere's faces sit inside the sphere by at most ~0.001 at level 4.
            assert!((d - exact).abs() < 3e-3, "{q:?}: {d} vs {exact}");
        }
    }
}
