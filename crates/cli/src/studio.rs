//! `idrag studio`: the browser editor ([`idrag_studio`]) on a model loaded the way
//! `idrag edit` loads it.

use crate::fields::FieldArgs;
use anyhow::{Context, Result};
use clap::Args;
use idrag_studio::{Document, ModelDocument, Studio};
use std::io::Write;
use std::net::{Ipv4Addr, SocketAddr};
use std::sync::Arc;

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

pub fn studio(a: StudioArgs) -> Result<()> {
    let opened = ModelDocument::open(&a.field.source())?;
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
