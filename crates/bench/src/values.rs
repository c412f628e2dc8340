//! `idrag bench values`: the value path's time on a batch of points, the kernel
//! time a binding (the Python package's `Model.values`) is measured against.

use idrag_app::{ModelSource, Result};
use rand::{Rng, SeedableRng, rngs::StdRng};

/// Which model and how many points.
#[derive(Clone, Debug)]
pub struct ValuesBenchOptions {
    pub source: ModelSource,
    pub points: usize,
    pub repeats: usize,
    pub seed: u64,
}

/// Seconds of each call of `Sdf::eval_batch` on the same points, uniform in
/// `[−1, 1]^dim`.
#[derive(Clone, Debug, serde::Serialize)]
pub struct ValuesBench {
    pub model: String,
    pub points: usize,
    pub seconds: Vec<f64>,
    pub median_seconds: f64,
    pub ns_per_point: f64,
}

pub fn values_bench(o: &ValuesBenchOptions) -> Result<ValuesBench> {
    idrag_limits::GEN_SAMPLES.check("points", o.points)?;
    if o.repeats == 0 {
        return idrag_app::refuse!("repeats", "must be at least 1");
    }
    let opened = idrag_app::open(&o.source)?;
    let dim = opened.dim();
    let mut rng = StdRng::seed_from_u64(o.seed);
    let points: Vec<[f32; 3]> = (0..o.points)
        .map(|_| {
            let mut p = [0.0; 3];
            for x in &mut p[..dim] {
                *x = rng.random_range(-1.0..1.0);
            }
            p
        })
        .collect();
    let sdf = opened.sdf();
    let mut out = vec![0.0; o.points];
    let seconds: Vec<f64> = (0..o.repeats)
        .map(|_| {
            let t = std::time::Instant::now();
            sdf.eval_batch(&points, &mut out);
            t.elapsed().as_secs_f64()
        })
        .collect();
    let all = seconds.clone();
    let median = super::median(&seconds);
    Ok(ValuesBench {
        model: o.source.title(),
        points: o.points,
        seconds: all,
        median_seconds: median,
        ns_per_point: median * 1e9 / o.points.max(1) as f64,
    })
}
