//! `fogvo-eval`: KITTI depth and odometry metrics without libtorch (starts in milliseconds).
//!
//! ```text
//! fogvo-eval eval-traj --gt poses/09.txt --pred result/09.txt --align 7dof [--json]
//! fogvo-eval snippets --poses poses/09.txt --times times/09.txt --length 5 --out gt_snippets/09
//! fogvo-eval eval-snippets --gt gt_snippets/09 --pred pred_snippets/09 [--json]
//! fogvo-eval eval-depth --gt gt_depth --pred pred_depth --cap 50 --crop garg [--no-median-scaling] [--json]
//! ```

use std::process::ExitCode;

use clap::Parser;
use fogvo_metrics::cli::{EvalCommand, run};

/// KITTI depth and odometry metrics (kitti-odom-eval and SfMLearner definitions), without libtorch.
#[derive(Parser, Debug)]
#[command(name = "fogvo-eval", version, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: EvalCommand,
}

/// Parses `args` (program name first), runs the subcommand and returns the exit status: 0, 1 for
/// bad input (the message, naming the file and line, on stderr), 2 for a usage error.
fn run_cli<I, T>(args: I) -> i32
where
    I: IntoIterator<Item = T>,
    T: Into<std::ffi::OsString> + Clone,
{
    let cli = match Cli::try_parse_from(args) {
        Ok(cli) => cli,
        Err(e) => {
            let _ = e.print();
            return e.exit_code();
        }
    };
    match run(&cli.command) {
        Ok(()) => 0,
        Err(e) => {
            eprintln!("fogvo-eval: error: {e}");
            1
        }
    }
}

fn main() -> ExitCode {
    ExitCode::from(u8::try_from(run_cli(std::env::args_os())).unwrap_or(1))
}

#[cfg(test)]
#[path = "../tests/fogvo_eval_bin.rs"]
mod bad_input;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_the_four_subcommands() {
        let parse = |args: &[&str]| Cli::try_parse_from(args).map(|c| c.command);
        assert!(matches!(
            parse(&[
                "fogvo-eval",
                "eval-traj",
                "--gt",
                "a",
                "--pred",
                "b",
                "--align",
                "scale_7dof"
            ]),
            Ok(EvalCommand::EvalTraj(_))
        ));
        assert!(matches!(
            parse(&[
                "fogvo-eval",
                "snippets",
                "--poses",
                "p",
                "--times",
                "t",
                "--out",
                "o"
            ]),
            Ok(EvalCommand::Snippets(_))
        ));
        assert!(matches!(
            parse(&[
                "fogvo-eval",
                "eval-snippets",
                "--gt",
                "a",
                "--pred",
                "b",
                "--json"
            ]),
            Ok(EvalCommand::EvalSnippets(_))
        ));
        assert!(matches!(
            parse(&[
                "fogvo-eval",
                "eval-depth",
                "--gt",
                "a",
                "--pred",
                "b",
                "--crop",
                "eigen"
            ]),
            Ok(EvalCommand::EvalDepth(_))
        ));
        assert!(parse(&["fogvo-eval", "eval-traj", "--gt", "a"]).is_err());
        assert!(
            parse(&[
                "fogvo-eval",
                "eval-depth",
                "--gt",
                "a",
                "--pred",
                "b",
                "--crop",
                "x"
            ])
            .is_err()
        );
    }

    #[test]
    fn a_bad_file_is_an_error_not_a_panic() {
        let cmd = Cli::try_parse_from([
            "fogvo-eval",
            "eval-traj",
            "--gt",
            "/nonexistent/gt.txt",
            "--pred",
            "p",
        ])
        .unwrap()
        .command;
        let e = run(&cmd).unwrap_err().to_string();
        assert!(e.starts_with("/nonexistent/gt.txt: "), "{e}");
    }
}
