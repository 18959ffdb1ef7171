//! The `sinew` command-line tool (commands in `cli/`).

mod cli;

use clap::Parser;

fn main() -> std::process::ExitCode {
    cli::main_with(cli::Cli::parse())
}
