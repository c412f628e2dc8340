//! Surface-adaptive marching cubes (3D) and squares (2D) over any value field.
//!
//! The fine lattice is the dense mesher's: `N` cells per side over `[-e, e]^d`, points
//! `-e + h·i` with `h = 2e/N`. Cells are refined from a coarse lattice (cells of `2^L`
//! fine cells) down to single fine cells, and a box is dropped only when known values
//! prove that no zero is inside. With a bound `L ≥ |∇f|`, `f` keeps its sign in the
//! ball `|p − q| < |f(q)| / L` around every known point `q` (the mean value theorem), so
//! a box that such balls cover holds no zero. The test ([`covered`]): one ball covers
//! the box if `|f(q)| > L ·` (the farthest the box reaches from `q`); else the box is
//! halved (twice at most) and every part must be covered. A cell is tested with its own
//! corners, and each child with its parent's corners before any of its own is
//! evaluated; a cell whose corners change sign is always kept.
//!
//! Values are evaluated once per lattice point, in one batch per level (neural fields
//! are cheap per batch), and kept in a sparse map, so memory grows with the surface,
//! not with `N^d`. The kept fine cells are triangulated with the dense mesher's tables
//! and vertex rule, in the dense mesher's cell order: where the bound holds, the mesh is
//! the dense mesh, vertex for vertex.
//!
//! The bound: a field's own proof ([`Lipschitz::Proven`]: exact distances, 1; a
//! procedural tree's Lipschitz arithmetic over the domain, which counts what its warps
//! stretch) or, for fields without one (neural decoders, whose trained bound is far
//! too loose), a measured one: the steepest slope `|Δf|/Δx` along the edges of a probe
//! lattice ([`AdaptiveOptions::probe`] cells per side) times
//! [`AdaptiveOptions::safety`]. A measured bound is verified as the mesher runs: where
//! a cell's corners are steeper than it, it is widened to the steepest slope seen (times
//! the safety factor) and the refinement is redone from the coarsest level
//! ([`Bound::widened`] counts how often); a bound measured before the run
//! ([`Lipschitz::Measured`], a live drag's) skips the lattice and is checked the same
//! way. That catches features the probe lattice
//! under-samples once any refined cell's edge crosses them; a feature narrower than
//! every cell that reaches it (a spike inside a dropped coarse cell) can still be
//! missed: only a proof rules that out.

use crate::marching::{CORNER, EDGES, cube_table, face_segments};
use crate::{MarchingSquaresOutput, Mesh};
use idrag_sdf::{Lipschitz, Sdf};
use rayon::prelude::*;
use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};

/// How the adaptive mesher bounds and refines.
#[derive(Clone, Debug)]
pub struct AdaptiveOptions {
    /// Fine cells per side (the dense mesher's resolution).
    pub resolution: usize,
    /// The domain `[-extent, extent]^d`.
    pub extent: f32,
    /// Multiplies a measured slope bound (fields without a proven one).
    pub safety: f32,
    /// Cells per side of the lattice on which a bound is measured.
    pub probe: usize,
    /// The most lattice values a run may hold: a bound too loose to skip much, or a
    /// surface too large, stops the run with [`Overrun`] instead of exhausting memory
    /// (a run peaks near 90 bytes a value, see `idrag_limits::ADAPTIVE_POINTS`).
    pub max_points: usize,
    /// Stop with [`Overrun`] at once when the probe lattice predicts more values than
    /// this (a caller that would rather sample the dense grid then).
    pub dense_above: Option<usize>,
}

impl Default for AdaptiveOptions {
    fn default() -> Self {
        AdaptiveOptions {
            resolution: 128,
            extent: 1.0,
            safety: 1.5,
            probe: 32,
            max_points: idrag_limits::ADAPTIVE_POINTS.max as usize,
            dense_above: None,
        }
    }
}

impl AdaptiveOptions {
    pub fn at(resolution: usize) -> Self {
        AdaptiveOptions {
            resolution,
            ..Default::default()
        }
    }
}

/// Where the slope bound came from.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum BoundSource {
    Proven,
    Measured,
}

/// A run that would have held more than [`AdaptiveOptions::max_points`] values.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Overrun {
    /// Values it would have held, at least (or as predicted).
    pub needed: usize,
    /// Values it had evaluated when it stopped.
    pub evaluated: usize,
    /// The bound in use then (none while measuring it).
    pub bound: Option<Bound>,
}

/// What the mesher did.
#[derive(Clone, Debug, PartialEq)]
pub struct AdaptiveStats {
    /// Field values computed (each lattice point once).
    pub evaluated: usize,
    /// Points of the dense lattice, `(N + 1)^d`, for comparison.
    pub dense_points: usize,
    /// The slope bound `L` used, and whence (none for a dense grid).
    pub bound: Option<Bound>,
    /// Whether every lattice point was evaluated (the dense mesher, asked for or
    /// taken because the bound skipped too little).
    pub dense: bool,
}

/// The slope bound an adaptive run used.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bound {
    /// `L ≥ |∇f|` (per unit of length).
    pub slope: f32,
    pub source: BoundSource,
    /// How often a measured bound was contradicted by corner values and widened.
    pub widened: usize,
}

/// Progress of a meshing run: lattice points evaluated so far, and the level being
/// refined (counting down to 0, the fine cells).
#[derive(Clone, Copy, Debug)]
pub struct MeshProgress {
    pub evaluated: usize,
    pub level: usize,
}

/// Lattice coordinates packed into one key (20 bits per axis).
fn key(c: [usize; 3]) -> u64 {
    c[0] as u64 | (c[1] as u64) << 20 | (c[2] as u64) << 40
}

fn unkey(k: u64) -> [usize; 3] {
    let m = (1 << 20) - 1;
    [k & m, (k >> 20) & m, k >> 40].map(|v| v as usize)
}

/// A cheap mixing hasher for lattice keys (std's SipHash costs more than a decoder's
/// value here).
#[derive(Default)]
struct KeyHasher(u64);

impl Hasher for KeyHasher {
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.write_u64(b as u64);
        }
    }
    fn write_u64(&mut self, k: u64) {
        let mut x = (self.0 ^ k).wrapping_add(0x9E37_79B9_7F4A_7C15);
        x = (x ^ (x >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        x = (x ^ (x >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        self.0 = x ^ (x >> 31);
    }
    fn finish(&self) -> u64 {
        self.0
    }
}

type Values = HashMap<u64, f32, BuildHasherDefault<KeyHasher>>;

/// The sparse lattice: values known so far, and how to evaluate more.
struct Lattice<'a> {
    sdf: &'a dyn Sdf,
    dim: usize,
    origin: f32,
    spacing: f32,
    values: Values,
    progress: &'a mut dyn FnMut(MeshProgress),
}

/// Points per evaluation batch: bounds the memory of one call and paces progress.
const BATCH: usize = 1 << 16;

impl Lattice<'_> {
    fn point(&self, c: [usize; 3]) -> [f32; 3] {
        let mut p = [0.0; 3];
        for k in 0..self.dim {
            p[k] = self.origin + self.spacing * c[k] as f32;
        }
        p
    }

    /// The points (by [`key`]) among `keys` not yet known, once each.
    fn missing(&self, mut keys: Vec<u64>) -> Vec<u64> {
        keys.par_sort_unstable();
        keys.dedup();
        let values = &self.values;
        keys.into_par_iter()
            .filter(|k| !values.contains_key(k))
            .collect()
    }

    /// Evaluates every point of `keys` (as [`Lattice::missing`] gives them), or
    /// refuses when that would take the lattice past `budget` points.
    fn ensure(&mut self, keys: Vec<u64>, level: usize, budget: usize) -> Result<(), Overrun> {
        let keys = self.missing(keys);
        if self.values.len() + keys.len() > budget {
            return Err(Overrun {
                needed: self.values.len() + keys.len(),
                evaluated: self.values.len(),
                bound: None,
            });
        }
        let mut vals = vec![0.0f32; BATCH.min(keys.len())];
        for chunk in keys.chunks(BATCH) {
            let pts: Vec<[f32; 3]> = chunk.iter().map(|&k| self.point(unkey(k))).collect();
            let v = &mut vals[..chunk.len()];
            self.sdf.eval_batch(&pts, v);
            self.values
                .extend(chunk.iter().copied().zip(v.iter().copied()));
            (self.progress)(MeshProgress {
                evaluated: self.values.len(),
                level,
            });
        }
        Ok(())
    }

    /// Evaluates the corners of `cells` (side `s`) not yet known, a slice of cells at
    /// a time so that their keys (8 per cell) stay few; refuses past `budget` values.
    fn ensure_corners(
        &mut self,
        cells: &[[usize; 3]],
        corners: &[[usize; 3]],
        s: usize,
        level: usize,
        budget: usize,
    ) -> Result<(), Overrun> {
        // Distinct cells have distinct lower corners, so the lattice will hold at least
        // as many values as there are cells.
        if cells.len() > budget {
            return Err(Overrun {
                needed: cells.len(),
                evaluated: self.values.len(),
                bound: None,
            });
        }
        for chunk in cells.chunks(BATCH / 2) {
            let keys: Vec<u64> = chunk
                .par_iter()
                .flat_map_iter(|c| {
                    corners
                        .iter()
                        .map(move |o| key([0, 1, 2].map(|k| c[k] + o[k] * s)))
                })
                .collect();
            self.ensure(keys, level, budget)?;
        }
        Ok(())
    }

    fn value(&self, c: [usize; 3]) -> f32 {
        self.values[&key(c)]
    }

    /// What a run at `resolution` evaluated, against the dense grid.
    fn stats(&self, resolution: usize, bound: Option<Bound>) -> AdaptiveStats {
        AdaptiveStats {
            evaluated: self.values.len(),
            dense_points: (resolution + 1).pow(self.dim as u32),
            bound,
            dense: false,
        }
    }
}

/// The corners of the cell with lower corner `c` and side `s`, with their values
/// (the first `corners.len()` entries: 4 in 2D, 8 in 3D).
fn corner_values(
    values: &Values,
    corners: &[[usize; 3]],
    c: [usize; 3],
    s: usize,
) -> [([usize; 3], f32); 8] {
    let mut out = [([0usize; 3], 0.0f32); 8];
    for (slot, o) in out.iter_mut().zip(corners) {
        let q = [0, 1, 2].map(|k| c[k] + o[k] * s);
        *slot = (q, values[&key(q)]);
    }
    out
}

/// How many times [`covered`] may halve a box.
const COVER_DEPTH: u32 = 2;

/// Whether the balls `|p − q| < |f(q)| / L` around known points cover the box
/// `[lo, lo + size]^dim` (lattice units; `slope` is `L` per lattice unit): then `f`
/// has no zero in it. One ball covers the box if `|f(q)|` exceeds `L ·` the farthest
/// the box reaches from `q`; otherwise the box is halved, up to `depth` times, and
/// every part must be covered.
fn covered(
    known: &[([usize; 3], f32)],
    lo: [f32; 3],
    size: f32,
    dim: usize,
    slope: f32,
    depth: u32,
) -> bool {
    let one = known.iter().any(|(q, v)| {
        let far: f32 = (0..dim)
            .map(|k| {
                let d = (q[k] as f32 - lo[k])
                    .abs()
                    .max((q[k] as f32 - lo[k] - size).abs());
                d * d
            })
            .sum::<f32>()
            .sqrt();
        v.abs() > slope * far
    });
    if one || depth == 0 {
        return one;
    }
    let half = size / 2.0;
    (0..1usize << dim).all(|o| {
        let part = [0, 1, 2].map(|k| {
            lo[k]
                + if k < dim && o >> k & 1 == 1 {
                    half
                } else {
                    0.0
                }
        });
        covered(known, part, half, dim, slope, depth - 1)
    })
}

/// The fine cells (lower corners, fine lattice coordinates) that can hold the zero
/// set, in the dense mesher's order (last axis slowest), with the lattice holding every
/// corner value.
fn refine<'a>(
    sdf: &'a dyn Sdf,
    opts: &AdaptiveOptions,
    progress: &'a mut dyn FnMut(MeshProgress),
) -> Result<(Lattice<'a>, Vec<[usize; 3]>, Bound), Overrun> {
    let dim = sdf.dim() as usize;
    let n = opts.resolution;
    let budget = opts.max_points;
    let spacing = 2.0 * opts.extent / n as f32;
    let mut lat = Lattice {
        sdf,
        dim,
        origin: -opts.extent,
        spacing,
        values: Values::default(),
        progress,
    };
    let corners: Vec<[usize; 3]> = CORNER
        .iter()
        .take(1 << dim)
        .map(|c| [c[0], c[1], c[2]])
        .collect();
    let span = |m: usize| {
        let mut v = vec![[0usize; 3]];
        for k in 0..dim {
            v = v
                .into_iter()
                .flat_map(|c| {
                    (0..m).map(move |i| {
                        let mut c = c;
                        c[k] = i;
                        c
                    })
                })
                .collect();
        }
        v
    };
    // The coarsest level: at least 8 cells per side, or where there is no proof, the
    // probe lattice (about `opts.probe` cells per side) that measures a bound. Its
    // values also predict the run's size.
    let proof = sdf.lipschitz(opts.extent);
    let per_side = match proof {
        Lipschitz::Proven(_) | Lipschitz::Measured(_) => 8,
        Lipschitz::Unknown => opts.probe,
    };
    let mut level = 0;
    while (n >> (level + 1)) >= 4 && n.div_ceil(1 << (level + 1)) >= per_side {
        level += 1;
    }
    let s = 1usize << level;
    let m = n.div_ceil(s);
    let pts: Vec<[usize; 3]> = span(m + 1).into_iter().map(|c| c.map(|v| v * s)).collect();
    lat.ensure(pts.iter().copied().map(key).collect(), level, budget)?;
    let (bound, source) = match proof {
        Lipschitz::Proven(l) => (l, BoundSource::Proven),
        // Measured elsewhere: checked and widened below like the lattice's.
        Lipschitz::Measured(l) => (l, BoundSource::Measured),
        Lipschitz::Unknown => {
            let mut slope = 0.0f32;
            for c in &pts {
                for k in 0..dim {
                    if c[k] + s <= m * s {
                        let mut d = *c;
                        d[k] += s;
                        let g = (lat.value(*c) - lat.value(d)).abs() / (s as f32 * spacing);
                        if g.is_finite() {
                            slope = slope.max(g);
                        }
                    }
                }
            }
            (slope * opts.safety, BoundSource::Measured)
        }
    };
    if let Some(limit) = opts.dense_above {
        // A fine cell is dropped only where `|f| > L h √d`: the share of probe points
        // below that predicts the share of the lattice the run will evaluate.
        let near = bound * spacing * (dim as f32).sqrt();
        let kept = pts
            .iter()
            .filter(|c| {
                let v = lat.value(**c).abs();
                v <= near || v.is_nan()
            })
            .count();
        let predicted =
            (kept as f64 / pts.len() as f64 * ((n + 1) as f64).powi(dim as i32)) as usize;
        if predicted > limit {
            return Err(Overrun {
                needed: predicted,
                evaluated: lat.values.len(),
                bound: Some(Bound {
                    slope: bound,
                    source,
                    widened: 0,
                }),
            });
        }
    }
    let top = level;
    let mut bound = bound;
    let mut widened = 0;
    let cells = 'refine: loop {
        let mut level = top;
        let s0 = 1usize << level;
        let mut cells: Vec<[usize; 3]> = span(n.div_ceil(s0))
            .into_iter()
            .map(|c| c.map(|v| v * s0))
            .collect();
        loop {
            let s = 1usize << level;
            let current = Bound {
                slope: bound,
                source,
                widened,
            };
            lat.ensure_corners(&cells, &corners, s, level, budget)
                .map_err(|o| Overrun {
                    bound: Some(current),
                    ..o
                })?;
            let values = &lat.values;
            let at = |c: [usize; 3]| corner_values(values, &corners, c, s);
            if source == BoundSource::Measured {
                // A measured bound is checked on every cell it is used on: corners
                // steeper than it disprove it, and the whole refinement is redone
                // with the steepest slope seen (times the safety factor), since
                // coarser levels may have dropped cells under the wrong bound.
                let steepest = cells
                    .par_iter()
                    .map(|&c| edge_slope(&at(c)[..corners.len()], dim) / (s as f32 * spacing))
                    .reduce(|| 0.0, f32::max);
                if steepest > bound {
                    bound = steepest * opts.safety;
                    widened += 1;
                    continue 'refine;
                }
            }
            cells = cells
                .into_par_iter()
                .filter(|&c| {
                    let own = at(c);
                    let own = &own[..corners.len()];
                    if own.iter().any(|(_, v)| !v.is_finite()) {
                        // Unknown territory: look closer (the fine level skips it as the
                        // dense mesher does).
                        return level > 0;
                    }
                    let neg = own.iter().any(|(_, v)| *v < 0.0);
                    let pos = own.iter().any(|(_, v)| *v >= 0.0);
                    let lo = c.map(|v| v as f32);
                    (neg && pos)
                        || (level > 0
                            && !covered(own, lo, s as f32, dim, bound * spacing, COVER_DEPTH))
                })
                .collect();
            if level == 0 {
                break 'refine cells;
            }
            level -= 1;
            let h = s / 2;
            let corners = &corners;
            cells = cells
                .par_iter()
                .flat_map_iter(|c| {
                    // The parent's corner values, known already, prove some children
                    // empty before any of their own corners is evaluated: `|f(q)| > L ·
                    // (the farthest a point of the child is from q)`.
                    let known = at(*c);
                    corners.iter().filter_map(move |o| {
                        let child = [0, 1, 2].map(|k| c[k] + o[k] * h);
                        if child[..dim].iter().any(|&v| v >= n) {
                            return None;
                        }
                        let lo = child.map(|v| v as f32);
                        let known = &known[..corners.len()];
                        let empty = covered(known, lo, h as f32, dim, bound * spacing, COVER_DEPTH);
                        (!empty).then_some(child)
                    })
                })
                .collect();
        }
    };
    let mut cells = cells;
    cells.sort_unstable_by_key(|c| (c[2], c[1], c[0]));
    let bound = Bound {
        slope: bound,
        source,
        widened,
    };
    Ok((lat, cells, bound))
}

/// The largest `|Δf|` along the edges of a cell, from its corner values (the corners
/// of an edge differ in one coordinate).
fn edge_slope(corners: &[([usize; 3], f32)], dim: usize) -> f32 {
    let mut worst = 0.0f32;
    for (i, (a, va)) in corners.iter().enumerate() {
        for (b, vb) in &corners[i + 1..] {
            let apart = (0..dim).filter(|&k| a[k] != b[k]).count();
            let d = (va - vb).abs();
            if apart == 1 && d.is_finite() {
                worst = worst.max(d);
            }
        }
    }
    worst
}

/// The zero set of a 3D field as a watertight triangle mesh with vertex normals,
/// evaluating the field only near it (an [`Overrun`] past `opts.max_points`).
pub fn marching_cubes_adaptive(
    sdf: &dyn Sdf,
    opts: &AdaptiveOptions,
    progress: &mut dyn FnMut(MeshProgress),
) -> Result<(Mesh, AdaptiveStats), Overrun> {
    assert_eq!(sdf.dim(), 3, "marching cubes needs a 3D field");
    let (lat, cells, bound) = refine(sdf, opts, progress)?;
    let mesh = triangulate(&lat, &cells);
    let stats = lat.stats(opts.resolution, Some(bound));
    Ok((mesh, stats))
}

/// The kept fine cells (in the dense mesher's order) triangulated with its tables
/// and vertex rule, normals from the facets.
fn triangulate(lat: &Lattice<'_>, cells: &[[usize; 3]]) -> Mesh {
    let table = cube_table();
    let mut ids: HashMap<u64, u32, BuildHasherDefault<KeyHasher>> = HashMap::default();
    let mut vertices = Vec::new();
    let mut faces = Vec::new();
    for c in cells {
        let mut vals = [0.0f32; 8];
        let mut case = 0usize;
        for (i, off) in CORNER.iter().enumerate() {
            vals[i] = lat.value([c[0] + off[0], c[1] + off[1], c[2] + off[2]]);
            if vals[i] < 0.0 {
                case |= 1 << i;
            }
        }
        for tri in &table[case] {
            let mut f = [0u32; 3];
            for (slot, &e) in f.iter_mut().zip(tri) {
                let (a, b, axis) = EDGES[e as usize];
                let pa = [0, 1, 2].map(|k| c[k] + CORNER[a][k]);
                *slot = *ids.entry(key(pa) << 2 | axis as u64).or_insert_with(|| {
                    let t = vals[a] / (vals[a] - vals[b]);
                    let mut p = lat.point(pa);
                    p[axis] += t * lat.spacing;
                    vertices.push(p);
                    (vertices.len() - 1) as u32
                });
            }
            faces.push(f);
        }
    }
    let mut mesh = Mesh {
        vertices,
        faces,
        normals: None,
    };
    mesh.compute_normals();
    mesh
}

/// The marching-cubes surface of a 3D field traced from `seeds`, points near it
/// (a previous mesh's vertices carried to the field, see [`crate::CarriedMesh`]):
/// the fine cells that hold a seed are evaluated, and from every cell the surface
/// crosses, the neighbour across each face whose corners change sign, until no new
/// cell is reached (a seed whose own cell the surface misses looks in the 26 around
/// it). The result is the dense mesh's, vertex for vertex, on every part
/// of the surface a seed's cell touches; a part no seed reaches (one that appeared
/// away from all of them) is missing, which only a full run
/// ([`marching_cubes_adaptive`]) rules out. It evaluates little more than the
/// corners of the surface's own cells, no bound needed.
pub fn marching_cubes_traced(
    sdf: &dyn Sdf,
    opts: &AdaptiveOptions,
    seeds: &[[f32; 3]],
    progress: &mut dyn FnMut(MeshProgress),
) -> Result<(Mesh, AdaptiveStats), Overrun> {
    assert_eq!(sdf.dim(), 3, "marching cubes needs a 3D field");
    let n = opts.resolution;
    let spacing = 2.0 * opts.extent / n as f32;
    let mut lat = Lattice {
        sdf,
        dim: 3,
        origin: -opts.extent,
        spacing,
        values: Values::default(),
        progress,
    };
    let cell_of = |p: &[f32; 3]| -> Option<[usize; 3]> {
        let c = p.map(|x| ((x + opts.extent) / spacing).floor());
        c.iter()
            .all(|v| v.is_finite() && *v >= 0.0 && *v < n as f32)
            .then(|| c.map(|v| v as usize))
    };
    let mut seen: std::collections::HashSet<u64, BuildHasherDefault<KeyHasher>> =
        Default::default();
    let mut frontier: Vec<[usize; 3]> = seeds
        .iter()
        .filter_map(cell_of)
        .filter(|c| seen.insert(key(*c)))
        .collect();
    let mut surface = Vec::new();
    let mut first = true;
    while !frontier.is_empty() {
        lat.ensure_corners(&frontier, &CORNER, 1, 0, opts.max_points)?;
        let mut next = Vec::new();
        for c in frontier {
            let inside: [bool; 8] =
                std::array::from_fn(|i| lat.value([0, 1, 2].map(|k| c[k] + CORNER[i][k])) < 0.0);
            if inside.iter().all(|&b| b == inside[0]) {
                // A seed a little off the surface: the surface may be in a neighbour.
                if first {
                    for o in 0..27 {
                        let m = [o % 3, o / 3 % 3, o / 9].map(|d| d as isize - 1);
                        let m: Option<Vec<usize>> = (0..3)
                            .map(|k| c[k].checked_add_signed(m[k]).filter(|&v| v < n))
                            .collect();
                        if let Some(m) = m {
                            let m = [m[0], m[1], m[2]];
                            if seen.insert(key(m)) {
                                next.push(m);
                            }
                        }
                    }
                }
                continue;
            }
            surface.push(c);
            for axis in 0..3 {
                for side in 0..2 {
                    let face = (0..8).filter(|&i| CORNER[i][axis] == side);
                    let mut signs = face.map(|i| inside[i]);
                    let first = signs.next();
                    if signs.all(|b| Some(b) == first) {
                        continue;
                    }
                    let mut m = c;
                    if side == 1 {
                        m[axis] += 1;
                    } else if let Some(v) = m[axis].checked_sub(1) {
                        m[axis] = v;
                    } else {
                        continue;
                    }
                    if m[axis] < n && seen.insert(key(m)) {
                        next.push(m);
                    }
                }
            }
        }
        frontier = next;
        first = false;
    }
    surface.sort_unstable_by_key(|c| (c[2], c[1], c[0]));
    let mesh = triangulate(&lat, &surface);
    let stats = lat.stats(n, None);
    Ok((mesh, stats))
}

/// The zero contour of a 2D field (as [`crate::marching_squares`] gives it), evaluating
/// the field only near it (an [`Overrun`] past `opts.max_points`).
pub fn marching_squares_adaptive(
    sdf: &dyn Sdf,
    opts: &AdaptiveOptions,
    progress: &mut dyn FnMut(MeshProgress),
) -> Result<(MarchingSquaresOutput, AdaptiveStats), Overrun> {
    assert_eq!(sdf.dim(), 2, "marching squares needs a 2D field");
    let (lat, cells, bound) = refine(sdf, opts, progress)?;
    let face = [0usize, 1, 3, 2];
    let mut out = MarchingSquaresOutput::default();
    let mut ids: HashMap<u64, u32, BuildHasherDefault<KeyHasher>> = HashMap::default();
    let mut segs = Vec::new();
    for c in &cells {
        let val = |k: usize| lat.value([c[0] + CORNER[k][0], c[1] + CORNER[k][1], 0]);
        let neg = face.map(|k| val(k) < 0.0);
        segs.clear();
        face_segments(&face, &neg, [0.0, 0.0, 1.0], 1.0, &mut segs);
        for &(ea, eb) in &segs {
            let mut id = |e: usize| {
                let (a, b, axis) = EDGES[e];
                let pa = [c[0] + CORNER[a][0], c[1] + CORNER[a][1], 0];
                *ids.entry(key(pa) << 2 | axis as u64).or_insert_with(|| {
                    let (va, vb) = (val(a), val(b));
                    let t = va / (va - vb);
                    let p = lat.point(pa);
                    let mut q = [p[0], p[1]];
                    q[axis] += t * lat.spacing;
                    out.points.push(q);
                    (out.points.len() - 1) as u32
                })
            };
            let s = [id(ea), id(eb)];
            out.segments.push(s);
        }
    }
    crate::marching::chain_loops(&mut out);
    let stats = lat.stats(opts.resolution, Some(bound));
    Ok((out, stats))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Grid, chamfer, marching_cubes, marching_squares};
    use idrag_sdf::FnSdf;

    fn dense(sdf: &dyn Sdf, res: usize) -> Mesh {
        let mut g = Grid::cube(res, 1.0);
        let pts: Vec<[f32; 3]> = (0..g.values.len())
            .map(|i| {
                g.point(
                    i % (res + 1),
                    (i / (res + 1)) % (res + 1),
                    i / (res + 1).pow(2),
                )
            })
            .collect();
        sdf.eval_batch(&pts, &mut g.values);
        marching_cubes(&g)
    }

    fn torus_and_ball(p: [f32; 3]) -> f32 {
        let q = [(p[0] * p[0] + p[2] * p[2]).sqrt() - 0.5, p[1]];
        let torus = q[0].hypot(q[1]) - 0.15;
        let ball = ((p[0] - 0.1).powi(2) + (p[1] - 0.55).powi(2) + p[2] * p[2]).sqrt() - 0.2;
        torus.min(ball)
    }

    #[test]
    fn with_a_proven_bound_the_mesh_is_the_dense_mesh() {
        let sdf = FnSdf::new(3, torus_and_ball).with_lipschitz(1.0);
        for res in [37, 64, 96] {
            let want = dense(&sdf, res);
            let (got, stats) =
                marching_cubes_adaptive(&sdf, &AdaptiveOptions::at(res), &mut |_| {}).unwrap();
            assert_eq!(got.vertices, want.vertices, "resolution {res}");
            assert_eq!(got.faces, want.faces, "resolution {res}");
            assert!(got.is_watertight());
            assert_eq!(got.components(), 2);
            assert_eq!(
                stats.bound,
                Some(Bound {
                    slope: 1.0,
                    source: BoundSource::Proven,
                    widened: 0
                })
            );
            assert!(
                stats.evaluated * 3 < stats.dense_points,
                "resolution {res}: {} of {} points",
                stats.evaluated,
                stats.dense_points
            );
        }
    }

    #[test]
    fn a_measured_bound_covers_a_field_steeper_than_a_distance() {
        // Three times a distance: slope 3, no proof given.
        let sdf = FnSdf::new(3, |p| 3.0 * torus_and_ball(p));
        let want = dense(&sdf, 80);
        let (got, stats) =
            marching_cubes_adaptive(&sdf, &AdaptiveOptions::at(80), &mut |_| {}).unwrap();
        assert_eq!(got.faces, want.faces);
        let Bound {
            slope: l, source, ..
        } = stats.bound.unwrap();
        assert_eq!(source, BoundSource::Measured);
        let want = 3.0 * AdaptiveOptions::default().safety;
        assert!(
            (0.95 * want..=1.01 * want).contains(&l),
            "safety × slope 3 = {want}, got {l}"
        );
        assert!(stats.evaluated * 2 < stats.dense_points);
    }

    #[test]
    fn a_measured_bound_misses_a_spike_narrower_than_a_probe_cell() {
        // A ball, and far from it a Gaussian dip of width 0.02 deep enough to cross zero
        // in a blob of radius 0.025, centred in a probe cell (spacing 1/16): its slope
        // (about 36) is invisible at the probe points.
        let spike = |p: [f32; 3]| {
            let ball = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt() - 0.4;
            let d2 = (p[0] - 0.71875).powi(2) + (p[1] - 0.34375).powi(2) + (p[2] - 0.53125).powi(2);
            ball - 1.2 * (-d2 / (2.0 * 0.02f32.powi(2))).exp()
        };
        let measured = FnSdf::new(3, spike);
        let dense_mesh = dense(&measured, 128);
        assert_eq!(
            dense_mesh.components(),
            2,
            "dense sees the ball and the spike"
        );
        let (got, _) =
            marching_cubes_adaptive(&measured, &AdaptiveOptions::at(128), &mut |_| {}).unwrap();
        assert_eq!(got.components(), 1, "the measured bound misses the spike");
        // The spike's true slope, given as a proof, finds it.
        let proven = FnSdf::new(3, spike).with_lipschitz(40.0);
        let (got, _) =
            marching_cubes_adaptive(&proven, &AdaptiveOptions::at(128), &mut |_| {}).unwrap();
        assert_eq!(got.components(), 2);
        assert!(
            chamfer(
                &got,
                &dense_mesh,
                crate::Sampling {
                    samples: 4000,
                    seed: 1
                }
            )
            .chamfer_l1
                < 1e-6
        );
    }

    #[test]
    fn a_measured_bound_that_corners_contradict_is_widened() {
        // A thin plate twisted 40 radians per unit: the probe lattice (spacing 1/16)
        // sees a fraction of its slope near the rim, which the refined cells then
        // reveal.
        let twisted = |p: [f32; 3]| {
            let (c, s) = ((40.0 * p[1]).cos(), (40.0 * p[1]).sin());
            let q = [c * p[0] - s * p[2], p[1], s * p[0] + c * p[2]];
            let d = [q[0].abs() - 0.8, q[1].abs() - 0.8, q[2].abs() - 0.02];
            let out = d.iter().map(|v| v.max(0.0).powi(2)).sum::<f32>().sqrt();
            out + d[0].max(d[1]).max(d[2]).min(0.0)
        };
        let sdf = FnSdf::new(3, twisted);
        let want = dense(&sdf, 128);
        let (got, stats) =
            marching_cubes_adaptive(&sdf, &AdaptiveOptions::at(128), &mut |_| {}).unwrap();
        let bound = stats.bound.unwrap();
        assert!(bound.widened >= 1, "{bound:?}");
        assert_eq!(got.components(), want.components());
        assert_eq!(got.faces.len(), want.faces.len());
        assert!(got.is_watertight());
    }

    /// A bound measured before the run ([`Lipschitz::Measured`]) far below the
    /// field's slope is checked like the mesher's own: widened, and the mesh is
    /// the dense one; passed as a proof, the same number drops the plate.
    #[test]
    fn a_bound_measured_before_the_run_is_checked_and_widened() {
        let plate = |p: [f32; 3]| {
            let d = [p[0].abs() - 0.6, p[1].abs() - 0.015, p[2].abs() - 0.6];
            let out = d.iter().map(|v| v.max(0.0).powi(2)).sum::<f32>().sqrt();
            // Steep: 20 times a distance.
            20.0 * (out + d[0].max(d[1]).max(d[2]).min(0.0))
        };
        let want = dense(&FnSdf::new(3, plate), 128);
        assert!(!want.faces.is_empty());
        struct Claimed<F>(FnSdf<F>, Lipschitz);
        impl<F: Fn([f32; 3]) -> f32 + Sync> Sdf for Claimed<F> {
            fn dim(&self) -> u8 {
                3
            }
            fn eval_batch(&self, points: &[[f32; 3]], out: &mut [f32]) {
                self.0.eval_batch(points, out)
            }
            fn lipschitz(&self, _extent: f32) -> Lipschitz {
                self.1
            }
        }
        let measured = Claimed(FnSdf::new(3, plate), Lipschitz::Measured(0.5));
        let (got, stats) =
            marching_cubes_adaptive(&measured, &AdaptiveOptions::at(128), &mut |_| {}).unwrap();
        let bound = stats.bound.unwrap();
        assert!(bound.widened >= 1 && bound.slope > 10.0, "{bound:?}");
        assert_eq!(got.faces.len(), want.faces.len());
        let proven = Claimed(FnSdf::new(3, plate), Lipschitz::Proven(0.5));
        let (dropped, _) =
            marching_cubes_adaptive(&proven, &AdaptiveOptions::at(128), &mut |_| {}).unwrap();
        assert!(
            dropped.faces.len() < want.faces.len() / 2,
            "{}",
            dropped.faces.len()
        );
    }

    #[test]
    fn contours_match_the_dense_marching_squares() {
        // An annulus and a disc: three loops.
        let f = |p: [f32; 3]| {
            let r = p[0].hypot(p[1]);
            let ring = (r - 0.5).abs() - 0.1;
            ring.min((p[0] - 0.05).hypot(p[1] + 0.02) - 0.15)
        };
        for sdf in [FnSdf::new(2, f).with_lipschitz(1.0), FnSdf::new(2, f)] {
            let res = 150;
            let (got, _) =
                marching_squares_adaptive(&sdf, &AdaptiveOptions::at(res), &mut |_| {}).unwrap();
            let v = crate::sample_square(&sdf, res, 1.0);
            let want = marching_squares([res + 1, res + 1], [-1.0; 2], 2.0 / res as f32, &v);
            assert_eq!(got.points, want.points);
            assert_eq!(got.segments, want.segments);
            assert_eq!(got.loops.len(), 3);
        }
    }

    #[test]
    fn a_traced_surface_is_the_dense_mesh_on_every_part_a_seed_reaches() {
        let sdf = FnSdf::new(3, torus_and_ball);
        let res = 48;
        let full = dense(&sdf, res);
        // One seed on the torus, one on the ball: both parts, vertex for vertex.
        let seeds = [[0.65, 0.0, 0.0], [0.1, 0.75, 0.0]];
        let opts = AdaptiveOptions::at(res);
        let (both, stats) = marching_cubes_traced(&sdf, &opts, &seeds, &mut |_| {}).unwrap();
        assert_eq!(
            (both.faces.len(), both.vertices.len(), both.components()),
            (full.faces.len(), full.vertices.len(), full.components())
        );
        assert!(both.faces == full.faces && both.vertices == full.vertices);
        assert!(stats.evaluated < stats.dense_points / 4, "{stats:?}");
        // A seed on the torus alone misses the ball; no seed near the surface, nothing.
        let (torus, _) = marching_cubes_traced(&sdf, &opts, &seeds[..1], &mut |_| {}).unwrap();
        assert!(!torus.faces.is_empty() && torus.faces.len() < full.faces.len());
        assert_eq!(torus.components(), 1);
        // A torus has χ = 0, a ball 2.
        let topology = |parts, euler| crate::Topology { parts, euler };
        assert_eq!(torus.topology(), topology(1, 0));
        assert_eq!(full.topology(), topology(2, 2));
        let (none, _) = marching_cubes_traced(
            &sdf,
            &opts,
            &[[0.0, 0.0, 0.0], [5.0, 0.0, f32::NAN]],
            &mut |_| {},
        )
        .unwrap();
        assert!(none.faces.is_empty());
    }
}
