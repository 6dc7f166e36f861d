//! `repro`: the fogvo reproduction app. Foggy data, the cycled-GAN trainer, evaluation and the paper's tables.
//!
//! Each subcommand lives in its own module; this file only parses the command line and dispatches.

use clap::{Parser, Subcommand};

mod ablation;
mod alloc;
mod data;
mod device;
mod eval;
mod export;
mod fog;
mod fsutil;
mod kitti;
mod plots;
#[cfg(test)]
mod reliability;
mod report;
mod seeds;
mod synth;
mod train;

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
    /// Render the embedded synthetic foggy driving world in the KITTI odometry layout.
    Synth(synth::SynthArgs),
    /// Index a KITTI-layout tree with the training data pipeline and measure the batch loader.
    Dataset(data::DatasetArgs),
    /// Synthesise fog over a KITTI tree (or one image) with the Foggy Cityscapes pipeline.
    Fog(fog::FogArgs),
    /// Train a variant of the cycled-GAN method from a config (`configs/<variant>.toml`).
    Train(train::TrainArgs),
    /// Evaluate a trained run: depth metrics or pose (snippet ATE, trajectories).
    #[command(subcommand)]
    Eval(eval::EvalCommand),
    /// Depth maps and a trajectory for any folder of frames, from a trained run.
    Infer(eval::InferArgs),
    /// Export a trained run's depth and pose nets as ONNX (+ model.json), checked with ONNX Runtime.
    Export(export::ExportArgs),
    /// Train and evaluate the ablation variants; write tables.md, tables.json, report.md and plots.
    Ablation(ablation::AblationArgs),
    /// Evaluate existing runs (optionally with trivial baselines) and write the tables and report.
    Report(ablation::ReportArgs),
    /// Tables 1 and 3 over seeds (mean ± std) and the variants' seed-paired ordering, from each seed's tables.json.
    Seeds(seeds::SeedsArgs),
    /// KITTI metrics without a trained run: `eval-traj`, `snippets`, `eval-snippets`, `eval-depth` (as fogvo-eval).
    #[command(flatten)]
    Metrics(fogvo_metrics::cli::EvalCommand),
}

/// Parses `args` (program name first), runs the command and returns the process exit status. An
/// ordinary error prints its message chain (`repro: error: outer: inner`) on stderr and gives 1, with
/// no backtrace whatever `RUST_BACKTRACE` says; a usage error prints clap's message and gives 2.
fn run_cli<I, T>(args: I) -> i32
where
    I: IntoIterator<Item = T>,
    T: Into<std::ffi::OsString> + Clone,
{
    run_cli_to(args, &mut std::io::stderr())
}

/// [`run_cli`] with the error messages written to `err` (the tests read them there).
fn run_cli_to<I, T>(args: I, err: &mut dyn std::io::Write) -> i32
where
    I: IntoIterator<Item = T>,
    T: Into<std::ffi::OsString> + Clone,
{
    let cli = match Cli::try_parse_from(args) {
        Ok(cli) => cli,
        Err(e) if !e.use_stderr() => {
            // --help, --version: clap's text on stdout
            let _ = e.print();
            return e.exit_code();
        }
        Err(e) => {
            let _ = write!(err, "{}", e.render());
            return e.exit_code();
        }
    };
    match dispatch(cli) {
        Ok(()) => 0,
        Err(e) => {
            let _ = writeln!(err, "repro: error: {e:#}");
            1
        }
    }
}

fn main() {
    std::process::exit(run_cli(std::env::args_os()));
}

fn dispatch(cli: Cli) -> anyhow::Result<()> {
    // Before any command starts its threads: the renderer's frame buffers or libtorch's tensors.
    let _ = alloc::tune(if matches!(cli.command, Command::Synth(_)) {
        alloc::Profile::Frames
    } else {
        alloc::Profile::Tensors
    });
    match cli.command {
        Command::Info => info(),
        Command::Synth(args) => synth::run(&args),
        Command::Dataset(args) => data::run(&args),
        Command::Fog(args) => fog::run(&args),
        Command::Train(args) => train::run(&args).map(|s| {
            println!("{}", serde_json::to_string_pretty(&s).unwrap_or_default());
        }),
        Command::Eval(cmd) => eval::run(&cmd),
        Command::Infer(args) => eval::infer(&args),
        Command::Export(args) => export::run(&args).map(|r| export::report(&args, &r)),
        Command::Ablation(args) => ablation::ablation(&args),
        Command::Report(args) => ablation::report_cmd(&args),
        Command::Seeds(args) => seeds::run(&args).map(|md| print!("{md}")),
        Command::Metrics(cmd) => Ok(fogvo_metrics::cli::run(&cmd)?),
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
