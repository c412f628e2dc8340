//! The command line's closed choices (`--path`, `--precision`, `--engine`, ...):
//! each a clap value enum that mirrors a library enum variant for variant, with the
//! conversion, so that the libraries know nothing of clap.

/// A clap value enum `$name` with the variants of the library enum `$target`, and
/// `From<$name> for $target`.
macro_rules! choice {
    ($(#[$m:meta])* $name:ident => $target:ty {
        $($(#[$vm:meta])* $v:ident),* $(,)?
    }) => {
        $(#[$m])*
        #[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
        pub enum $name {
            $($(#[$vm])* $v),*
        }
        impl From<$name> for $target {
            fn from(x: $name) -> Self {
                match x {
                    $($name::$v => <$target>::$v),*
                }
            }
        }
    };
}

choice! {
    /// What computes the training gradients.
    TrainEngine => idrag_train::Engine {
        /// The hand-written fused step (SIREN layers, Lipschitz normalisation, latents).
        Fused,
        /// burn's autodiff (the reference).
        Burn,
    }
}

choice! {
    /// How `idrag mesh` samples the field.
    MeshMethod => idrag_mesh::Meshing {
        /// Evaluate the field only near its zero set.
        Adaptive,
        /// Evaluate every grid point.
        Dense,
    }
}

choice! {
    /// Which derivative path `idrag probe` uses.
    ProbePath => idrag_app::probe::ProbePath {
        /// Stacked burn autodiff (every tensor-built field).
        Reference,
        /// Forward-mode jets through the decoder's layers.
        Fast,
    }
}

choice! {
    /// The derivative path of the reference edit.
    EditPath => idrag_drag::DerivativePath {
        /// The hand-written jets kernel (the editor's default for decoders).
        Kernel,
        /// Forward-mode jets on burn tensors.
        Fast,
        /// Stacked burn autodiff.
        Reference,
    }
}

choice! {
    /// Float precision of an edit.
    Precision => idrag_drag::Precision {
        F32,
        F64,
    }
}

choice! {
    /// The decoder a training benchmark steps.
    TrainSize => idrag_bench::TrainSize {
        /// 4 × 256, 3D.
        Mid3d,
        /// DeepSDF's 8 × 512 with the latent re-injected at layer 4.
        #[value(name = "8x512")]
        Deep,
    }
}

choice! {
    /// The curvature term of the drag benchmark's full method.
    CurvatureForm => idrag_bench::drag::CurvatureForm {
        /// The paper's `w (κ − κ⁰)²`.
        Absolute,
        /// The residual divided by the source's curvature scale.
        Relative,
    }
}

choice! {
    /// How `idrag render` draws a 3D field.
    Renderer => idrag_app::view::Renderer {
        /// Rasterise the adaptive mesh and shade it with ∇f.
        Mesh,
        /// Sphere-trace the field (the slow reference).
        Trace,
    }
}

choice! {
    /// Which optimiser an edit runs.
    SolverMethod => idrag_drag::Optimizer {
        /// Levenberg–Marquardt with continuation (the default).
        Lm,
        /// Adam, the paper's optimiser.
        Adam,
    }
}

choice! {
    /// How `reconstruct` and `eval --data` fit a latent code.
    FitSolver => idrag_train::ReconstructSolver {
        /// Levenberg–Marquardt on the decoder kernel (seconds).
        Lm,
        /// DeepSDF's 800 Adam steps on burn's autodiff (minutes; the reference).
        Adam,
    }
}
