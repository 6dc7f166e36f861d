//! `repro`: the fogvo reproduction app. Foggy data, the cycled-GAN trainer, evaluation and the paper's tables.
//!
//! Each subcommand lives in its own module; this file only parses the command line and dispatches.

use clap::{Parser, Subcommand};

mod device;

/// Self-supervised monocular VO and depth in fog: data, training, evaluation, tables.
#[derive(Parser, Debug)]
#[command(name = "repro", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Print the libtorch build and the devices it sees.
    Info,
}

fn main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    match cli.command {
        Command::Info => info(),
    }
}

fn info() -> anyhow::Result<()> {
    println!("fogvo repro {}", env!("CARGO_PKG_VERSION"));
    let cuda_lib = device::load_cuda_backend();
    println!("libtorch_cuda loaded: {cuda_lib}");
    println!("cuda available: {}", tch::Cuda::is_available());
    println!("cudnn available: {}", tch::Cuda::cudnn_is_available());
    println!("cuda devices: {}", tch::Cuda::device_count());
    println!("cpu threads: {}", tch::get_num_threads());
    Ok(())
}
