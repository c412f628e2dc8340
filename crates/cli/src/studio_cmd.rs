//! `idrag studio`: the browser editor ([`idrag_studio`]) on a model loaded the way
//! `idrag edit` loads it.

use crate::fields::{FieldArgs, Loaded};
use crate::with_field;
use anyhow::{Context, Result, bail};
use clap::Args;
use idrag_drag::{DragError, EditResult, EditSpec};
use idrag_field::Field;
use idrag_render::Sdf;
use idrag_studio::{Document, ModelKind, Studio};
use std::io::Write;
use std::net::{Ipv4Addr, SocketAddr};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

#[derive(Args, Debug)]
// `idrag studio` alone opens the paper's emoji.
#[command(mut_arg("model", |a| a.required(false).default_value("emoji")))]
pub struct StudioArgs {
    #[command(flatten)]
    pub field: FieldArgs,
    /// Port on 127.0.0.1 (0: any free port; the URL is printed).
    #[arg(long, default_value_t = 8080)]
    pub port: u16,
}

/// A loaded procedural model or checkpoint, as the studio edits it.
struct Opened {
    loaded: Loaded,
    replay: String,
}

/// Runs `$body` with `$f` bound to a copy of the loaded field moved to θ.
macro_rules! at_theta {
    ($opened:expr, $theta:expr, $f:ident => $body:expr) => {
        match &$opened.loaded {
            Loaded::Procedural(p) => {
                let mut $f = p.as_ref().clone();
                $f.theta = $theta.to_vec();
                $body
            }
            Loaded::Neural(n) => {
                let mut $f = n.field.clone();
                $f.code = $theta.to_vec();
                $body
            }
            Loaded::Mesh(_) => unreachable!("meshes are refused when the studio opens"),
        }
    };
}

impl Document for Opened {
    fn dim(&self) -> usize {
        self.loaded.dim()
    }
    fn describe(&self) -> String {
        with_field!(&self.loaded, f => f.describe(), mesh => String::new())
    }
    fn kind(&self) -> ModelKind {
        match self.loaded {
            Loaded::Neural(_) => ModelKind::Neural,
            _ => ModelKind::Procedural,
        }
    }
    fn parameter_names(&self) -> Vec<String> {
        with_field!(&self.loaded, f => f.theta_names(), mesh => Vec::new())
    }
    fn bounds(&self) -> Option<Vec<(f64, f64)>> {
        with_field!(&self.loaded, f => f.theta_bounds(), mesh => None)
    }
    fn theta0(&self) -> Vec<f64> {
        self.loaded.theta()
    }
    fn sdf_at<'a>(&'a self, theta: &[f64]) -> Box<dyn Sdf + 'a> {
        self.loaded.sdf_at(theta)
    }
    fn check(&self, theta: &[f64], spec: &EditSpec) -> Result<(), DragError> {
        at_theta!(self, theta, f => idrag_drag::check(&f, spec))
    }
    fn solve(
        &self,
        theta: &[f64],
        spec: &EditSpec,
        baseline: bool,
        progress: &mut dyn FnMut(usize, usize, f64),
        cancel: &AtomicBool,
    ) -> Result<EditResult, DragError> {
        at_theta!(self, theta, f => idrag_drag::solve_cancellable(&f, spec, baseline, progress, cancel))
    }
    fn replay_command(&self) -> String {
        self.replay.clone()
    }
}

/// The `idrag edit` line that replays an exported edit file on this model.
fn replay_command(a: &FieldArgs) -> String {
    let mut cmd = format!("idrag edit --model {}", a.model);
    if let Some(i) = a.shape {
        cmd += &format!(" --shape {i}");
    }
    if let Some(l) = &a.latent {
        cmd += &format!(" --latent {}", l.display());
    }
    cmd + " --spec edit.json --out edit-out"
}

pub fn studio(a: StudioArgs) -> Result<()> {
    let loaded = Loaded::load(&a.field)?;
    if let Loaded::Mesh(_) = loaded {
        bail!(
            "a mesh has no parameters to edit; open a procedural model or a checkpoint with --shape"
        );
    }
    let opened = Opened {
        loaded,
        replay: replay_command(&a.field),
    };
    let describe = opened.describe();
    let studio = Studio::new(Arc::new(opened));
    let addr = SocketAddr::from((Ipv4Addr::LOCALHOST, a.port));
    idrag_studio::run(studio, addr, |bound| {
        println!("idrag studio: {describe}");
        println!("open http://{bound}/ (Ctrl-C stops the server)");
        // The URL is what a script waits for; do not leave it in a buffer.
        let _ = std::io::stdout().flush();
    })
    .context("idrag studio")
}
