//! `idrag devices`: the burn backends this build has and the GPU adapters it finds.

use anyhow::Result;
use clap::Args;

#[derive(Args, Debug)]
pub struct DevicesArgs {
    #[arg(long)]
    pub json: bool,
}

pub fn devices(a: DevicesArgs) -> Result<()> {
    let s = idrag_app::device::survey();
    if a.json {
        println!("{}", serde_json::to_string_pretty(&s)?);
        return Ok(());
    }
    println!("backends in this build: {}", s.built.join(", "));
    for (name, feature) in &s.not_built {
        println!("  not built: {name} (cargo feature `{feature}`)");
    }
    if !s.adapters.is_empty() {
        println!("adapters:");
    }
    for d in &s.adapters {
        println!(
            "  --device {:<9} {} ({}; {})",
            d.device, d.name, d.kind, d.driver
        );
    }
    for n in &s.notes {
        println!("{n}");
    }
    println!(
        "the fused CPU kernels (meshing, rendering, edits, the fused training engine, Levenberg–Marquardt fits) run on this CPU with {} threads",
        std::thread::available_parallelism().map_or(1, |n| n.get())
    );
    Ok(())
}
