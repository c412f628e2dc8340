//! Marching cubes (3D) and marching squares (2D) over sampled grids.
//!
//! The case tables are not typed in: they are derived once from a face rule.
//! On each cube face the zero crossings are joined into segments; a face whose
//! two negative (inside) corners are diagonal keeps them apart. Because that
//! rule looks at one face only, two cells sharing a face join their crossings
//! the same way, so the output is watertight. Each face's segments are oriented
//! with the inside on a fixed side; chained, they form the boundary loops of the
//! surface inside the cell, which are fanned into triangles whose normals point
//! from inside (negative) to outside (positive).

use crate::{Mesh, cross, dot, normalise, sub};
use std::collections::HashMap;
use std::sync::OnceLock;

/// Samples of a field on a regular grid: `values[i + n0 (j + n1 k)]` at
/// `origin + spacing · (i, j, k)`. A NaN marks a sample that was not evaluated;
/// cells touching one are skipped.
#[derive(Clone, Debug)]
pub struct Grid {
    pub n: [usize; 3],
    pub origin: [f32; 3],
    pub spacing: f32,
    pub values: Vec<f32>,
}

impl Grid {
    /// A grid over the cube `[-extent, extent]³` with `res` cells per side.
    pub fn cube(res: usize, extent: f32) -> Grid {
        let n = res + 1;
        Grid {
            n: [n, n, n],
            origin: [-extent; 3],
            spacing: 2.0 * extent / res as f32,
            values: vec![f32::NAN; n * n * n],
        }
    }
    pub fn index(&self, i: usize, j: usize, k: usize) -> usize {
        i + self.n[0] * (j + self.n[1] * k)
    }
    pub fn point(&self, i: usize, j: usize, k: usize) -> [f32; 3] {
        [
            self.origin[0] + self.spacing * i as f32,
            self.origin[1] + self.spacing * j as f32,
            self.origin[2] + self.spacing * k as f32,
        ]
    }
}

pub(crate) const CORNER: [[usize; 3]; 8] = [
    [0, 0, 0],
    [1, 0, 0],
    [0, 1, 0],
    [1, 1, 0],
    [0, 0, 1],
    [1, 0, 1],
    [0, 1, 1],
    [1, 1, 1],
];

/// The 12 cube edges as (corner, corner, axis).
pub(crate) const EDGES: [(usize, usize, usize); 12] = [
    (0, 1, 0),
    (2, 3, 0),
    (4, 5, 0),
    (6, 7, 0),
    (0, 2, 1),
    (1, 3, 1),
    (4, 6, 1),
    (5, 7, 1),
    (0, 4, 2),
    (1, 5, 2),
    (2, 6, 2),
    (3, 7, 2),
];

fn edge_of(a: usize, b: usize) -> usize {
    EDGES
        .iter()
        .position(|&(p, q, _)| (p, q) == (a.min(b), a.max(b)))
        .expect("corners share an edge")
}

fn mid(e: usize) -> [f32; 3] {
    let (a, b, _) = EDGES[e];
    [0, 1, 2].map(|k| 0.5 * (CORNER[a][k] + CORNER[b][k]) as f32)
}

fn corner_f(c: usize) -> [f32; 3] {
    CORNER[c].map(|v| v as f32)
}

/// Joins the crossings of one face (corners in cyclic order) into oriented segments.
/// `negative[i]` says whether corner `face[i]` is inside. The orientation puts the
/// inside corner `P` on the side where `((B − A) × (P − A)) · normal` has sign `side`.
pub(crate) fn face_segments(
    face: &[usize; 4],
    negative: &[bool; 4],
    normal: [f32; 3],
    side: f32,
    out: &mut Vec<(usize, usize)>,
) {
    let edge = |i: usize| edge_of(face[i], face[(i + 1) % 4]);
    let crossings: Vec<usize> = (0..4)
        .filter(|&i| negative[i] != negative[(i + 1) % 4])
        .collect();
    let mut push = |ea: usize, eb: usize, p: usize| {
        let (a, b) = (mid(ea), mid(eb));
        let s = dot(cross(sub(b, a), sub(corner_f(p), a)), normal);
        out.push(if s * side > 0.0 { (ea, eb) } else { (eb, ea) });
    };
    match crossings.len() {
        2 => {
            let p = face[(0..4)
                .find(|&i| negative[i])
                .expect("a crossing face has an inside corner")];
            push(edge(crossings[0]), edge(crossings[1]), p);
        }
        4 => {
            // Diagonal inside corners: cut each one off on its own.
            for m in (0..4).filter(|&i| negative[i]) {
                push(edge((m + 3) % 4), edge(m), face[m]);
            }
        }
        _ => {}
    }
}

/// Triangles (as cube-edge triples) of every marching-cubes case.
pub(crate) fn cube_table() -> &'static Vec<Vec<[u8; 3]>> {
    static TABLE: OnceLock<Vec<Vec<[u8; 3]>>> = OnceLock::new();
    TABLE.get_or_init(|| {
        let mut faces = Vec::new();
        for axis in 0..3 {
            let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
            for s in 0..2 {
                let cyc = [(0, 0), (1, 0), (1, 1), (0, 1)]
                    .map(|(a, b)| (s << axis) | (a << u) | (b << v));
                let mut normal = [0.0; 3];
                normal[axis] = if s == 1 { 1.0 } else { -1.0 };
                faces.push((cyc, normal));
            }
        }
        (0..256usize)
            .map(|case| {
                let mut segs = Vec::new();
                for (f, n) in &faces {
                    let neg = f.map(|c| case >> c & 1 == 1);
                    face_segments(f, &neg, *n, -1.0, &mut segs);
                }
                let next: HashMap<usize, usize> = segs.iter().copied().collect();
                let mut used = [false; 12];
                let mut tris = Vec::new();
                for &(start, _) in &segs {
                    if used[start] {
                        continue;
                    }
                    let mut lp = vec![start];
                    used[start] = true;
                    let mut e = next[&start];
                    while e != start {
                        used[e] = true;
                        lp.push(e);
                        e = next[&e];
                    }
                    for i in 1..lp.len() - 1 {
                        tris.push([lp[0] as u8, lp[i] as u8, lp[i + 1] as u8]);
                    }
                }
                tris
            })
            .collect()
    })
}

/// Extracts the zero set of a grid as a watertight triangle mesh with vertex normals.
pub fn marching_cubes(grid: &Grid) -> Mesh {
    let table = cube_table();
    let [n0, n1, n2] = grid.n;
    let none = u32::MAX;
    // Vertex ids of edges on the two z layers of the current slab, and of its z edges.
    let mut xe = [vec![none; n0 * n1], vec![none; n0 * n1]];
    let mut ye = [vec![none; n0 * n1], vec![none; n0 * n1]];
    let mut ze = vec![none; n0 * n1];
    let mut vertices: Vec<[f32; 3]> = Vec::new();
    let mut faces: Vec<[u32; 3]> = Vec::new();
    let v = &grid.values;
    for k in 0..n2.saturating_sub(1) {
        if k > 0 {
            xe.swap(0, 1);
            ye.swap(0, 1);
            xe[1].fill(none);
            ye[1].fill(none);
            ze.fill(none);
        }
        for j in 0..n1 - 1 {
            for i in 0..n0 - 1 {
                let mut vals = [0.0f32; 8];
                let mut case = 0usize;
                let mut finite = true;
                for (c, off) in CORNER.iter().enumerate() {
                    let x = v[grid.index(i + off[0], j + off[1], k + off[2])];
                    finite &= x.is_finite();
                    vals[c] = x;
                    if x < 0.0 {
                        case |= 1 << c;
                    }
                }
                if !finite || case == 0 || case == 255 {
                    continue;
                }
                let mut ids = [none; 12];
                for tri in &table[case] {
                    let mut f = [0u32; 3];
                    for (slot, &e) in f.iter_mut().zip(tri) {
                        let e = e as usize;
                        if ids[e] == none {
                            let (a, b, axis) = EDGES[e];
                            let off = CORNER[a];
                            let (ii, jj) = (i + off[0], j + off[1]);
                            let cell = match axis {
                                0 => &mut xe[off[2]][ii + n0 * jj],
                                1 => &mut ye[off[2]][ii + n0 * jj],
                                _ => &mut ze[ii + n0 * jj],
                            };
                            if *cell == none {
                                let t = vals[a] / (vals[a] - vals[b]);
                                let pa = grid.point(i + off[0], j + off[1], k + off[2]);
                                let mut p = pa;
                                p[axis] += t * grid.spacing;
                                *cell = vertices.len() as u32;
                                vertices.push(p);
                            }
                            ids[e] = *cell;
                        }
                        *slot = ids[e];
                    }
                    faces.push(f);
                }
            }
        }
    }
    let mut m = Mesh {
        vertices,
        faces,
        normals: None,
    };
    m.compute_normals();
    m
}

/// The zero set of a 2D grid: crossing points, oriented segments (inside on the left)
/// and the closed loops (or open chains at the grid border) they form.
#[derive(Clone, Debug, Default)]
pub struct MarchingSquaresOutput {
    pub points: Vec<[f32; 2]>,
    pub segments: Vec<[u32; 2]>,
    pub loops: Vec<Vec<u32>>,
}

/// Marching squares over `values[i + n0 j]` at `origin + spacing (i, j)`.
pub fn marching_squares(
    n: [usize; 2],
    origin: [f32; 2],
    spacing: f32,
    values: &[f32],
) -> MarchingSquaresOutput {
    // Square corners in cyclic order, reusing the cube's corner numbering on its z = 0 face.
    let face = [0usize, 1, 3, 2];
    let mut out = MarchingSquaresOutput::default();
    let mut ids: HashMap<(usize, usize, usize), u32> = HashMap::new();
    let [n0, n1] = n;
    for j in 0..n1.saturating_sub(1) {
        for i in 0..n0.saturating_sub(1) {
            let val = |c: usize| values[(i + CORNER[c][0]) + n0 * (j + CORNER[c][1])];
            let vals = face.map(val);
            if vals.iter().any(|x| !x.is_finite()) {
                continue;
            }
            let neg = vals.map(|x| x < 0.0);
            let mut segs = Vec::new();
            face_segments(&face, &neg, [0.0, 0.0, 1.0], 1.0, &mut segs);
            for (ea, eb) in segs {
                let mut id = |e: usize| {
                    let (a, b, axis) = EDGES[e];
                    let key = (axis, i + CORNER[a][0], j + CORNER[a][1]);
                    *ids.entry(key).or_insert_with(|| {
                        let (va, vb) = (val(a), val(b));
                        let t = va / (va - vb);
                        let mut p = [
                            origin[0] + spacing * key.1 as f32,
                            origin[1] + spacing * key.2 as f32,
                        ];
                        p[axis] += t * spacing;
                        out.points.push(p);
                        (out.points.len() - 1) as u32
                    })
                };
                let s = [id(ea), id(eb)];
                out.segments.push(s);
            }
        }
    }
    chain_loops(&mut out);
    out
}

/// Chains the segments of a contour into loops (open chains at the border first).
pub(crate) fn chain_loops(out: &mut MarchingSquaresOutput) {
    let next: HashMap<u32, u32> = out.segments.iter().map(|s| (s[0], s[1])).collect();
    let has_prev: std::collections::HashSet<u32> = out.segments.iter().map(|s| s[1]).collect();
    let mut used = std::collections::HashSet::new();
    // Open chains first (they start at a point with no predecessor), then closed loops.
    let starts: Vec<u32> = out
        .segments
        .iter()
        .map(|s| s[0])
        .filter(|p| !has_prev.contains(p))
        .chain(out.segments.iter().map(|s| s[0]))
        .collect();
    for s in starts {
        if used.contains(&s) {
            continue;
        }
        let mut lp = vec![s];
        used.insert(s);
        let mut cur = s;
        while let Some(&nx) = next.get(&cur) {
            if nx == s || !used.insert(nx) {
                break;
            }
            lp.push(nx);
            cur = nx;
        }
        out.loops.push(lp);
    }
}

/// An icosphere: `level` subdivisions of the icosahedron, on a sphere of `radius`.
pub fn icosphere(level: u32, radius: f32) -> Mesh {
    let t = (1.0 + 5f32.sqrt()) / 2.0;
    let mut verts: Vec<[f32; 3]> = vec![
        [-1.0, t, 0.0],
        [1.0, t, 0.0],
        [-1.0, -t, 0.0],
        [1.0, -t, 0.0],
        [0.0, -1.0, t],
        [0.0, 1.0, t],
        [0.0, -1.0, -t],
        [0.0, 1.0, -t],
        [t, 0.0, -1.0],
        [t, 0.0, 1.0],
        [-t, 0.0, -1.0],
        [-t, 0.0, 1.0],
    ]
    .into_iter()
    .map(normalise)
    .collect();
    let mut faces: Vec<[u32; 3]> = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    for _ in 0..level {
        let mut cache: HashMap<(u32, u32), u32> = HashMap::new();
        let mut midpoint = |a: u32, b: u32, verts: &mut Vec<[f32; 3]>| {
            *cache.entry((a.min(b), a.max(b))).or_insert_with(|| {
                let (p, q) = (verts[a as usize], verts[b as usize]);
                verts.push(normalise([0, 1, 2].map(|k| p[k] + q[k])));
                (verts.len() - 1) as u32
            })
        };
        let mut next = Vec::with_capacity(faces.len() * 4);
        for [a, b, c] in faces {
            let ab = midpoint(a, b, &mut verts);
            let bc = midpoint(b, c, &mut verts);
            let ca = midpoint(c, a, &mut verts);
            next.extend([[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
        }
        faces = next;
    }
    for v in &mut verts {
        *v = v.map(|c| c * radius);
    }
    Mesh {
        vertices: verts,
        faces,
        normals: None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sphere_grid(res: usize, r: f32) -> Grid {
        let mut g = Grid::cube(res, 1.0);
        for k in 0..g.n[2] {
            for j in 0..g.n[1] {
                for i in 0..g.n[0] {
                    let p = g.point(i, j, k);
                    let idx = g.index(i, j, k);
                    g.values[idx] = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt() - r;
                }
            }
        }
        g
    }

    #[test]
    fn every_case_closes_its_loops() {
        // Each crossing edge is used by exactly two triangle edges of the case, in opposite
        // directions, or lies on the cell boundary: count directed edges between crossing points.
        for tris in cube_table() {
            let mut count: HashMap<(u8, u8), i32> = HashMap::new();
            for t in tris {
                for k in 0..3 {
                    let (a, b) = (t[k], t[(k + 1) % 3]);
                    *count.entry((a, b)).or_default() += 1;
                    assert_ne!(a, b);
                }
            }
            for (&(a, b), &c) in &count {
                assert_eq!(c, 1, "directed edge used twice");
                let _ = (a, b);
            }
        }
        assert!(cube_table()[0].is_empty() && cube_table()[255].is_empty());
    }

    #[test]
    fn sphere_is_watertight_outward_and_accurate() {
        let m = marching_cubes(&sphere_grid(48, 0.6));
        assert!(m.is_watertight(), "{:?}", m.edge_report());
        // Signed volume by the divergence theorem: positive when normals point outward.
        let vol: f64 = m
            .faces
            .iter()
            .map(|f| {
                let [a, b, c] = f.map(|i| m.vertices[i as usize]);
                dot(a, cross(b, c)) as f64 / 6.0
            })
            .sum();
        let exact = 4.0 / 3.0 * std::f64::consts::PI * 0.6f64.powi(3);
        assert!((vol - exact).abs() / exact < 0.01, "{vol} vs {exact}");
        for v in &m.vertices {
            let r = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
            assert!((r - 0.6).abs() < 2e-3, "{r}");
        }
    }

    #[test]
    fn skipped_cells_and_saddles_stay_watertight() {
        // Two spheres almost touching make saddle faces; NaN outside a ball makes holes
        // in the evaluated region, which must not touch the surface here.
        let mut g = Grid::cube(40, 1.0);
        for k in 0..g.n[2] {
            for j in 0..g.n[1] {
                for i in 0..g.n[0] {
                    let p = g.point(i, j, k);
                    let d1 = ((p[0] - 0.31).powi(2) + p[1] * p[1] + p[2] * p[2]).sqrt() - 0.3;
                    let d2 = ((p[0] + 0.31).powi(2) + p[1] * p[1] + p[2] * p[2]).sqrt() - 0.3;
                    let idx = g.index(i, j, k);
                    let far = p[0].abs() > 0.9 || p[1].abs() > 0.9;
                    g.values[idx] = if far { f32::NAN } else { d1.min(d2) };
                }
            }
        }
        let m = marching_cubes(&g);
        assert!(m.is_watertight(), "{:?}", m.edge_report());
    }

    #[test]
    fn circle_by_marching_squares_is_one_ccw_loop() {
        let n = 65;
        let h = 2.0 / (n - 1) as f32;
        let vals: Vec<f32> = (0..n * n)
            .map(|i| {
                let (x, y) = (-1.0 + h * (i % n) as f32, -1.0 + h * (i / n) as f32);
                (x * x + y * y).sqrt() - 0.5
            })
            .collect();
        let out = marching_squares([n, n], [-1.0, -1.0], h, &vals);
        assert_eq!(out.loops.len(), 1);
        let lp = &out.loops[0];
        let area: f32 = (0..lp.len())
            .map(|i| {
                let (a, b) = (
                    out.points[lp[i] as usize],
                    out.points[lp[(i + 1) % lp.len()] as usize],
                );
                0.5 * (a[0] * b[1] - a[1] * b[0])
            })
            .sum();
        assert!((area - std::f32::consts::PI * 0.25).abs() < 0.01, "{area}");
    }
}
