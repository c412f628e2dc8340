//! The `idrag` command line: clap subcommands that wire the library crates.
//!
//! Every subcommand is one walk along the flow of the README (data → training
//! → fields → editing → images); the logic lives in the library crates, this
//! crate only parses arguments, shows progress and reports errors.

mod bench;
mod choices;
mod commands;
mod edit;
mod eval;
mod examples;
mod fields;
mod geometry;
mod progress;
mod studio;
mod train;

use clap::Parser;

pub use commands::Cli;

/// Runs `idrag` with the process arguments.
pub fn main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    commands::run(cli)
}
