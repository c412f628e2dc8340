//! The interactive editor in the browser (`idrag studio`): a local HTTP server
//! with an embedded page on which a user clicks a point of the shape, drags it, and
//! sees the shape follow (paper §4: "a simple interactive tool").
//!
//! The server owns one opened model (a [`Document`]) and any number of sessions,
//! each an edit history with undo/redo and at most one running edit. Edits run on
//! their own threads with progress and cancellation; rendering, picking and
//! meshing ask the field only for values, so any model `idrag edit` takes works.
//! 3D drags follow the paper: the target lies on the plane through the picked
//! point parallel to the screen (the page computes it from the camera), and the
//! view is rendered at a lower resolution while the camera moves.
//!
//! ```no_run
//! let opened = idrag_studio::ModelDocument::open(&idrag_app::ModelSource::named("emoji")).unwrap();
//! let studio = idrag_studio::Studio::new(std::sync::Arc::new(opened));
//! idrag_studio::run(studio, "127.0.0.1:8080".parse().unwrap(), |addr| {
//!     println!("open http://{addr}/");
//! })
//! .unwrap();
//! ```

mod api;
mod document;
mod error;
mod jobs;
pub use idrag_app::live;
mod live_job;
mod pick;
mod server;
mod session;
mod sessions;
mod stream;
mod surface;
mod views;

pub use api::{MESH_TOKEN, Studio};
pub use document::{Document, ModelDocument, ModelKind};
pub use jobs::{JobKind, JobState, JobStatus, MAX_ITERATIONS, Phase};
pub use pick::{Picked, SNAP_3D, pick_3d, snap_2d, snap_3d};
pub use session::{Entry, Outcome, Session, export_spec};
pub use stream::take_message;
pub use surface::{DEFAULT_RESOLUTION, encode as encode_surface};

use std::net::SocketAddr;

/// Why the server could not run.
#[derive(Debug, thiserror::Error)]
pub enum StudioError {
    #[error(
        "cannot listen on {addr}: {source} (is another studio running there? choose another port)"
    )]
    Bind {
        addr: SocketAddr,
        source: std::io::Error,
    },
    #[error("the server stopped: {0}")]
    Serve(std::io::Error),
}

/// Serves the studio on `addr` until the process ends; `ready` is told the bound
/// address (port 0 picks a free one).
pub fn run(
    studio: Studio,
    addr: SocketAddr,
    ready: impl FnOnce(SocketAddr),
) -> Result<(), StudioError> {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .map_err(StudioError::Serve)?;
    rt.block_on(async move {
        let listener = tokio::net::TcpListener::bind(addr)
            .await
            .map_err(|source| StudioError::Bind { addr, source })?;
        let bound = listener.local_addr().map_err(StudioError::Serve)?;
        ready(bound);
        server::serve(listener, studio.router())
            .await
            .map_err(StudioError::Serve)
    })
}

#[cfg(test)]
mod tests;
