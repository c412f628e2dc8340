//! DeepSDF sampling around any distance source.

use idrag_mesh::{Mesh, MeshDistance, sample_surface};
use rand::{Rng, SeedableRng, rngs::StdRng};
use rand_distr::{Distribution, Normal};
use rayon::prelude::*;

use idrag_dataset::Array;

/// Anything with a surface to sample and a signed distance to it.
pub trait DistanceSource: Sync {
    /// 2 or 3.
    fn dim(&self) -> u8;
    /// `n` points on the surface, uniformly by area (3D) or length (2D); z = 0 in 2D.
    fn surface_points(&self, n: usize, rng: &mut StdRng) -> Vec<[f32; 3]>;
    /// True Euclidean signed distance (negative inside).
    fn signed_distance(&self, p: [f32; 3]) -> f32;
}

/// How many samples and how they are spread (DeepSDF's defaults, docs/training.md).
#[derive(Clone, Debug)]
pub struct SampleConfig {
    /// Samples per shape.
    pub samples: usize,
    /// Share of samples near the surface.
    pub near_fraction: f64,
    /// Variances of the two perturbations of each surface point.
    pub variances: [f64; 2],
    pub seed: u64,
}

impl Default for SampleConfig {
    fn default() -> Self {
        SampleConfig {
            samples: 500_000,
            near_fraction: 47.0 / 50.0,
            variances: [0.005, 0.0005],
            seed: 0,
        }
    }
}

/// The samples of one shape, split by sign as DeepSDF stores them.
#[derive(Clone, Debug)]
pub struct Samples {
    pub pos: Array,
    pub neg: Array,
    pub surface: usize,
    pub uniform: usize,
}

/// Draws DeepSDF samples from `source`.
pub fn sample(source: &dyn DistanceSource, cfg: &SampleConfig) -> Samples {
    let d = source.dim() as usize;
    let mut rng = StdRng::seed_from_u64(cfg.seed);
    let n_uniform = ((cfg.samples as f64) * (1.0 - cfg.near_fraction)).round() as usize;
    let n_near = cfg.samples - n_uniform;
    let n_surface = n_near.div_ceil(2);
    let surf = source.surface_points(n_surface, &mut rng);
    let mut pts: Vec<[f32; 3]> = Vec::with_capacity(cfg.samples);
    let noise = cfg
        .variances
        .map(|v| Normal::new(0.0, v.sqrt()).expect("variance is positive"));
    'outer: for s in &surf {
        for nd in &noise {
            if pts.len() == n_near {
                break 'outer;
            }
            let mut q = *s;
            for c in q.iter_mut().take(d) {
                *c += nd.sample(&mut rng) as f32;
            }
            pts.push(q);
        }
    }
    for _ in 0..n_uniform {
        let mut q = [0.0f32; 3];
        for c in q.iter_mut().take(d) {
            *c = rng.random_range(-1.0..1.0);
        }
        pts.push(q);
    }
    let sdf: Vec<f32> = pts
        .par_iter()
        .with_min_len(256)
        .map(|&p| source.signed_distance(p))
        .collect();
    let (mut pos, mut neg) = (Vec::new(), Vec::new());
    for (p, s) in pts.iter().zip(&sdf) {
        let row = if *s >= 0.0 { &mut pos } else { &mut neg };
        row.extend_from_slice(&p[..d]);
        row.push(*s);
    }
    let w = d + 1;
    Samples {
        pos: Array::new(vec![pos.len() / w, w], pos),
        neg: Array::new(vec![neg.len() / w, w], neg),
        surface: surf.len(),
        uniform: n_uniform,
    }
}

/// A mesh (already normalised) as a distance source: BVH distance, winding-number sign.
pub struct MeshSource {
    pub mesh: Mesh,
    pub distance: MeshDistance,
}

impl MeshSource {
    pub fn new(mesh: Mesh) -> MeshSource {
        let distance = MeshDistance::new(&mesh);
        MeshSource { mesh, distance }
    }
}

impl DistanceSource for MeshSource {
    fn dim(&self) -> u8 {
        3
    }
    fn surface_points(&self, n: usize, rng: &mut StdRng) -> Vec<[f32; 3]> {
        sample_surface(&self.mesh, n, rng.random()).points
    }
    fn signed_distance(&self, p: [f32; 3]) -> f32 {
        self.distance.signed_distance(p)
    }
}
