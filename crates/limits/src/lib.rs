//! The limits on what a user can ask for, in one place.
//!
//! Every size a user controls (a grid resolution, an image size, a network's width,
//! an iteration count, an expression's length) is checked against a [`Limit`] here
//! before anything is allocated or run, so that a typo such as `--resolution 100000`
//! is an error that names the input and the bound instead of a 120 GB allocation and
//! an abort. The bounds are generous for real use on a laptop (a 2048³ adaptive mesh,
//! a 4096 × 4096 decoder layer, a million solver iterations) and each says how to go
//! further where that makes sense.
//!
//! ```
//! use idrag_limits::IMAGE_SIZE;
//! assert!(IMAGE_SIZE.check("--size", 512).is_ok());
//! let e = IMAGE_SIZE.check("--size", 100_000).unwrap_err();
//! assert!(e.to_string().contains("--size"));
//! ```

use std::fmt;

/// An inclusive range a count or size must lie in, with its name and the reason.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Limit {
    /// What is limited, e.g. "grid resolution".
    pub what: &'static str,
    pub min: u64,
    pub max: u64,
    /// Why the bound is where it is, or how to go beyond it.
    pub note: &'static str,
}

/// A value outside its [`Limit`], naming the input that gave it (a command-line
/// parser that names the option itself passes an empty input).
#[derive(Clone, Debug, PartialEq)]
pub struct LimitError {
    pub input: String,
    pub value: String,
    pub limit: Limit,
}

impl fmt::Display for LimitError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if !self.input.is_empty() {
            write!(f, "{} = ", self.input)?;
        }
        let l = &self.limit;
        write!(
            f,
            "{} is outside {}..={}, the limit on the {} ({})",
            self.value, l.min, l.max, l.what, l.note
        )
    }
}

impl std::error::Error for LimitError {}

impl Limit {
    /// `value` if it lies in the range, else an error naming `input`.
    pub fn check(&self, input: impl fmt::Display, value: usize) -> Result<usize, LimitError> {
        if (self.min..=self.max).contains(&(value as u64)) {
            Ok(value)
        } else {
            Err(self.error(input, value))
        }
    }

    /// [`check`](Self::check) for a number that arrives as a float (a JSON `1e9`).
    pub fn check_f64(&self, input: impl fmt::Display, value: f64) -> Result<usize, LimitError> {
        if value.is_finite()
            && value.fract() == 0.0
            && (self.min as f64..=self.max as f64).contains(&value)
        {
            Ok(value as usize)
        } else {
            Err(self.error(input, value))
        }
    }

    /// The error for `value`, for callers that test the range themselves.
    pub fn error(&self, input: impl fmt::Display, value: impl fmt::Display) -> LimitError {
        LimitError {
            input: input.to_string(),
            value: value.to_string(),
            limit: *self,
        }
    }
}

/// A number as a message shows it: plainly (`-1`, `0.5`), or in exponent form when
/// very large or small (`1e39`, not forty digits).
pub fn show(v: f64) -> String {
    if v != 0.0 && v.is_finite() && !(1e-4..1e6).contains(&v.abs()) {
        format!("{v:e}")
    } else {
        format!("{v}")
    }
}

/// A count with its noun, singular for one: `1 step`, `8 steps`.
pub fn count(n: usize, noun: &str) -> String {
    if n == 1 {
        format!("1 {noun}")
    } else {
        format!("{n} {noun}s")
    }
}

const fn limit(what: &'static str, min: u64, max: u64, note: &'static str) -> Limit {
    Limit {
        what,
        min,
        max,
        note,
    }
}

/// Training epochs (and the epoch counts of a schedule: checkpoints, halvings).
pub const EPOCHS: Limit = limit(
    "epoch count",
    1,
    1_000_000,
    "a million epochs of the smallest dataset take days",
);
/// Marching cubes / squares grids (`mesh`, `eval`, `gen --resolution`). The adaptive
/// mesher's memory grows with the surface: 2048³ of a sphere is 1.2 GB.
pub const GRID_RESOLUTION: Limit = limit(
    "grid resolution",
    4,
    2048,
    "the adaptive mesher's finest grid; below 4 there is no surface to find",
);
/// Lattice values one adaptive run may hold. With the keys of the cells being refined,
/// a run peaks near 90 bytes a value, so this caps a mesh at about 1.5 GB (the
/// largest `--resolution` of a thin shell fits; a field the slope bound cannot prune
/// falls back to the dense grid below 513³ or is refused).
pub const ADAPTIVE_POINTS: Limit = limit(
    "adaptive mesher's lattice values",
    1,
    16_000_000,
    "about 1.5 GB; lower the resolution, or mesh densely below 513³",
);
/// Dense grids hold every value: 512³ is 0.5 GB of f32.
pub const DENSE_RESOLUTION: Limit = limit(
    "dense grid resolution",
    4,
    512,
    "a dense grid stores all N³ values; use the adaptive mesher beyond 512",
);
/// The grid on which `eval` compares decoded and true shapes.
pub const EVAL_RESOLUTION: Limit = limit(
    "evaluation grid resolution",
    16,
    1024,
    "coarser grids cannot resolve a shape, so IoU and Chamfer would mean nothing",
);
/// Pictures (`render`, `edit`, `compare`, `--size`).
pub const IMAGE_SIZE: Limit = limit(
    "image size in pixels",
    16,
    4096,
    "a 4096² picture of a neural field already takes minutes",
);
/// The studio's pictures (`GET view`).
pub const STUDIO_IMAGE_SIZE: Limit = limit(
    "studio picture size in pixels",
    16,
    1024,
    "the page shows one picture per update; larger ones would not keep the rate",
);
/// The studio's meshes of 3D sessions.
pub const STUDIO_MESH_RESOLUTION: Limit = limit(
    "studio mesh resolution",
    16,
    256,
    "the browser redraws the whole mesh on every frame",
);

/// Hidden sine layers of a decoder.
pub const DECODER_LAYERS: Limit = limit(
    "number of decoder layers",
    1,
    32,
    "deeper SIRENs do not train without special initialisation",
);
/// Width of a decoder's hidden layers.
pub const DECODER_HIDDEN: Limit = limit(
    "decoder width",
    1,
    4096,
    "a 4096 × 4096 layer is 64 MB of weights and its Adam state three times that",
);
/// Length of a shape's latent code.
pub const DECODER_LATENT: Limit = limit(
    "latent code length",
    0,
    1024,
    "DeepSDF uses 256; the table of codes grows with the number of shapes",
);
/// Samples drawn per shape for one training step.
pub const SAMPLES_PER_SHAPE: Limit = limit(
    "samples per shape per step",
    2,
    1 << 20,
    "each sample costs the decoder's activations in memory during the step",
);
/// Shapes in one training step.
pub const SHAPES_PER_BATCH: Limit = limit(
    "shapes per training batch",
    1,
    4096,
    "a batch holds every sample's activations",
);
/// Samples `gen` writes per shape.
pub const GEN_SAMPLES: Limit = limit(
    "samples per generated shape",
    1,
    1 << 24,
    "DeepSDF uses 500,000; 16 M samples are 256 MB per shape",
);
/// Shapes `gen` makes in one dataset.
pub const GEN_COUNT: Limit = limit(
    "number of generated shapes",
    1,
    1 << 20,
    "split larger collections into several datasets",
);

/// How far a latent code given by the user (numbers or a file) may lie from the
/// training codes' mean, in their spreads (`‖(z − μ)/σ‖/√d`, about 1 for a training
/// code): far beyond any shape the decoder learned, and where its values head for
/// overflow (a code of 1e30 gives NaN). Generous, since a barely trained decoder's
/// codes hardly spread at all (a code fitted to a new shape then lies 150 away); an
/// edit that leaves the training codes is noted in its report long before.
pub const LATENT_DISTANCE: Limit = limit(
    "distance of a latent code from the training codes' mean, in their spreads",
    0,
    10_000,
    "a training code lies about 1 away",
);
/// Solver iterations per step of an edit (and of `reconstruct`'s latent fit).
pub const ITERATIONS: Limit = limit(
    "number of iterations",
    1,
    1_000_000,
    "the paper's edits use 2,000",
);
/// Steps of a multi-step drag.
pub const STEPS: Limit = limit(
    "number of drag steps",
    1,
    1000,
    "Fig. 8 uses 4; iterations × steps is the work",
);
/// Constraints of one edit.
pub const CONSTRAINTS: Limit = limit(
    "number of constraints",
    1,
    256,
    "every constraint costs a Hessian per iteration",
);
/// Entries kept of an edit's energy trace in `report.json` (it is decimated to fit).
pub const ENERGY_TRACE: Limit = limit(
    "energy trace length",
    1,
    1000,
    "longer traces are decimated",
);

/// Characters of one expression in a model file.
pub const EXPRESSION_CHARS: Limit = limit(
    "expression length in characters",
    1,
    4096,
    "name a sub-expression by a parameter instead",
);
/// Nesting depth of one expression (parentheses, functions, operator chains).
pub const EXPRESSION_DEPTH: Limit = limit(
    "expression nesting depth",
    1,
    64,
    "deeper expressions are evaluated recursively and could overflow the stack",
);
/// Vertices of a `polygon` in a model file.
pub const POLYGON_VERTICES: Limit = limit(
    "number of polygon vertices",
    3,
    512,
    "the derivative paths cost a term per edge; use a mesh or font outline for more",
);

/// Open studio sessions; the least recently used idle one is closed for a new one.
pub const STUDIO_SESSIONS: Limit = limit(
    "number of studio sessions",
    1,
    32,
    "each session holds its model and history",
);
/// Edits the studio solves at the same time (across sessions).
pub const STUDIO_JOBS: Limit = limit(
    "number of concurrent studio edits",
    1,
    4,
    "each solve takes a core; more would only queue behind each other",
);
/// Live streams open at once on one studio session (a page needs one; a reload
/// or a second tab, a few).
pub const STUDIO_STREAMS_PER_SESSION: Limit = limit(
    "number of open live streams of one studio session",
    1,
    4,
    "a page listens to one live drag at a time",
);
/// Live streams open at once on one studio, across sessions: well below its
/// connection cap, so that open streams never keep the page's other requests out.
pub const STUDIO_STREAMS: Limit = limit(
    "number of open live streams of a studio",
    1,
    8,
    "each stream holds one of the studio's 64 connections",
);
/// Iterations of one studio edit.
pub const STUDIO_ITERATIONS: Limit = limit(
    "number of iterations of a studio edit",
    1,
    200_000,
    "run longer edits from the command line",
);
/// Constraints of one studio edit.
pub const STUDIO_CONSTRAINTS: Limit = limit(
    "number of constraints of a studio edit",
    1,
    64,
    "a person drags a few points at a time",
);

/// Every limit, for documentation and tests.
pub const ALL: &[Limit] = &[
    EPOCHS,
    GRID_RESOLUTION,
    ADAPTIVE_POINTS,
    DENSE_RESOLUTION,
    EVAL_RESOLUTION,
    IMAGE_SIZE,
    STUDIO_IMAGE_SIZE,
    STUDIO_MESH_RESOLUTION,
    DECODER_LAYERS,
    DECODER_HIDDEN,
    DECODER_LATENT,
    SAMPLES_PER_SHAPE,
    SHAPES_PER_BATCH,
    GEN_SAMPLES,
    GEN_COUNT,
    LATENT_DISTANCE,
    ITERATIONS,
    STEPS,
    CONSTRAINTS,
    ENERGY_TRACE,
    EXPRESSION_CHARS,
    EXPRESSION_DEPTH,
    POLYGON_VERTICES,
    STUDIO_SESSIONS,
    STUDIO_JOBS,
    STUDIO_STREAMS_PER_SESSION,
    STUDIO_STREAMS,
    STUDIO_ITERATIONS,
    STUDIO_CONSTRAINTS,
];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_refusal_names_the_input_the_value_and_the_bound() {
        let e = GRID_RESOLUTION.check("--resolution", 100_000).unwrap_err();
        let s = e.to_string();
        assert!(
            s.starts_with("--resolution = 100000 is outside 4..=2048"),
            "{s}"
        );
        assert!(s.contains("grid resolution"), "{s}");
        assert_eq!(GRID_RESOLUTION.check("--resolution", 2048), Ok(2048));
        assert!(GRID_RESOLUTION.check("--resolution", 3).is_err());
    }

    #[test]
    fn floats_must_be_whole_and_in_range() {
        assert_eq!(ITERATIONS.check_f64("iterations", 400.0), Ok(400));
        for v in [1e9, 0.5, f64::NAN, f64::INFINITY, -1.0, 0.0] {
            assert!(ITERATIONS.check_f64("iterations", v).is_err(), "{v}");
        }
    }

    #[test]
    fn every_limit_is_a_non_empty_range_with_a_note() {
        for l in ALL {
            assert!(l.min <= l.max && !l.note.is_empty(), "{l:?}");
        }
    }
}
