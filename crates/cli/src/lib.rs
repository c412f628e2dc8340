//! The `idrag` command line: clap subcommands that wire the library crates.
//!
//! Every subcommand is one walk along the flow of the README (data → training
//! → fields → editing → images); the logic lives in the library crates, this
//! crate only parses arguments, shows progress and reports errors.

mod bench_cmd;
mod choices;
mod commands;
mod edit_cmd;
mod eval_cmd;
mod examples_cmd;
mod fields;
mod gen_cmd;
mod progress;
mod studio_cmd;
mod train_cmd;

use clap::Parser;

pub use commands::Cli;

/// Runs `idrag` with the process arguments.
pub fn main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    commands::run(cli)
}
