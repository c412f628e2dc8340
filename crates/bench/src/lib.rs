//! The benchmarks' problems and measurements (`idrag bench`, `docs/benchmarks.md`),
//! on the public API of the library crates: speed figures are measured here and
//! never asserted in timed tests. Each returns its figures as a `Serialize`
//! struct; the front end prints them or writes them as JSON.
//!
//! - [`values_bench`], [`mesh_bench`], [`train_bench`], [`derivatives_bench`]: the
//!   fast paths' speed;
//! - [`drag`], [`neural`], [`edit_bench`], [`run_reference`]: edits on procedural
//!   families, on trained decoders and on the reference problems, scored against
//!   their intended shapes or against a reference implementation's figures;
//! - [`live`]: the studio's live drag, without HTTP and through it.

pub mod drag;
pub mod live;
mod mesh;
pub mod neural;
mod reference;
mod train;
mod values;

pub use mesh::{MeshBench, MeshBenchOptions, MeshRun, mesh_bench};
pub use reference::{
    EditBench, EditBenchOptions, ReferenceProblem, ReferenceRun, deep_problem, edit_bench,
    load_reference, run_reference,
};
pub use train::{
    DerivativesBench, DerivativesBenchOptions, TrainBench, TrainBenchOptions, TrainSize,
    derivatives_bench, train_bench,
};
pub use values::{ValuesBench, ValuesBenchOptions, values_bench};

/// A figure's median ([`idrag_app::metrics::median`]; NaN, which JSON writes as
/// `null`, when there is no finite value).
pub fn median(v: &[f64]) -> f64 {
    idrag_app::metrics::median(v.iter().copied()).unwrap_or(f64::NAN)
}

/// The Euclidean distance between two points.
pub(crate) fn dist(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).powi(2))
        .sum::<f64>()
        .sqrt()
}
