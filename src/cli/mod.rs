//! The `sinew` command line: one module per command, [`render`] for the
//! output they share.

use clap::{Parser, Subcommand};
use std::io::Write;

use sinew::io::Config;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// The error message of a write to a closed standard output: the program
/// ends quietly (as `cat` does, see [`main_with`]).
pub(crate) const STDOUT_CLOSED: &str = "\u{0}standard output closed";

/// Exit status when standard output was closed: 141 = 128 + SIGPIPE, what
/// a shell reports for `cat` in the same place.
pub(crate) const EXIT_STDOUT_CLOSED: u8 = 141;

/// Write to standard output; a closed pipe becomes [`STDOUT_CLOSED`], any
/// other failure an error naming standard output.
pub(crate) fn write_stdout(args: std::fmt::Arguments, newline: bool) -> Result<(), String> {
    let mut o = std::io::stdout().lock();
    o.write_fmt(args)
        .and_then(|_| if newline { o.write_all(b"\n") } else { Ok(()) })
        .map_err(stdout_error)
}

fn stdout_error(e: std::io::Error) -> String {
    if e.kind() == std::io::ErrorKind::BrokenPipe {
        STDOUT_CLOSED.to_string()
    } else {
        format!("standard output: {e}")
    }
}

/// `println!` that returns `Err` (with `?`) instead of panicking when
/// standard output is closed or fails.
macro_rules! outln {
    () => { $crate::cli::write_stdout(format_args!(""), true)? };
    ($($a:tt)*) => { $crate::cli::write_stdout(format_args!($($a)*), true)? };
}

/// `print!` that returns `Err` (with `?`) instead of panicking.
macro_rules! out {
    ($($a:tt)*) => { $crate::cli::write_stdout(format_args!($($a)*), false)? };
}

/// `eprintln!` that never panics (a closed standard error loses the message).
macro_rules! errln {
    ($($a:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stderr().lock(), $($a)*);
    }};
}

pub mod calibrate;
pub mod check;
pub mod filter;
pub mod fk;
pub mod hardware;
pub mod plan;
pub mod render;
pub mod replay;
pub mod report;
pub mod run;
pub mod simulate;
pub mod workspace;

#[derive(Parser)]
#[command(
    name = "sinew",
    version,
    about = "Real-time trajectory optimization for tendon-driven continuum robots"
)]
pub struct Cli {
    #[command(subcommand)]
    /// The command.
    pub command: Command,
}

#[derive(Subcommand)]
pub enum Command {
    /// Validate a configuration file and print a short summary.
    Check {
        /// Configuration file (TOML).
        config: PathBuf,
    },
    /// Forward kinematics: tip pose, curvatures and tendon lengths for a configuration.
    Fk {
        /// Configuration file (TOML).
        config: PathBuf,
        /// Configuration q = θx1,θy1,θx2,θy2,… [rad], comma separated.
        #[arg(long, allow_hyphen_values = true)]
        q: String,
        /// Print one JSON object instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Plan one sliding window (WINDOW.json) with the SQP planner.
    Plan {
        /// Configuration file (TOML).
        config: PathBuf,
        /// Window file (JSON; schema in the README).
        window: PathBuf,
        /// QP backend (overrides the window file's `solver.backend`).
        #[arg(long)]
        solver: Option<String>,
        /// Print one JSON object instead of a summary.
        #[arg(long)]
        json: bool,
    },
    /// Filter a MediaPipe landmark stream (JSON lines) into a target
    /// trajectory and report Table I (raw vs filtered velocity statistics).
    Filter {
        /// Configuration file (TOML) with a [camera] section.
        config: PathBuf,
        /// Landmark stream, one JSON frame per line (`-`: standard input).
        landmarks: PathBuf,
        /// Print one JSON object instead of the table.
        #[arg(long)]
        json: bool,
        /// Write the filtered trajectory (CSV) and a Fig. 6-style SVG here.
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Run the paper's experiments in closed-loop simulation and report
    /// Tables I and II.
    Simulate {
        /// Configuration file (TOML) with [camera], [simulation] and [[scenario]].
        config: PathBuf,
        /// Scenario name, or `all`.
        #[arg(long, default_value = "all")]
        scenario: String,
        /// QP backend (overrides [simulation] solver).
        #[arg(long)]
        solver: Option<String>,
        /// Random seed of the camera noise.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Shorten every scenario by this factor (0 < f ≤ 1).
        #[arg(long, default_value_t = 1.0)]
        duration_scale: f64,
        /// Print one JSON object instead of the tables.
        #[arg(long)]
        json: bool,
        /// Write per-step CSV and Fig. 6/7-style SVG plots here.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Record every step as MCAP (Foxglove schemas) to this file.
        #[arg(long)]
        record: Option<PathBuf>,
    },
    /// Re-run the estimator and planner on a recording's frames (MCAP from
    /// `simulate --record`) and report Tables I and II.
    Replay {
        /// The recording (MCAP).
        recording: PathBuf,
        /// QP backend (default: the recorded one).
        #[arg(long)]
        solver: Option<String>,
        /// Print one JSON object instead of the tables.
        #[arg(long)]
        json: bool,
        /// Record the replay as a new MCAP file.
        #[arg(long)]
        record: Option<PathBuf>,
    },
    /// The paper's figures from a recording: Fig. 6, Fig. 7 and a 3-D
    /// backbone snapshot sequence, as SVG and PNG.
    Report {
        /// The recording (MCAP).
        recording: PathBuf,
        /// Output directory (created if missing).
        #[arg(long)]
        out: PathBuf,
    },
    /// Sample the reachable workspace: CSV of tip positions and an SVG picture.
    Workspace {
        /// Configuration file (TOML).
        config: PathBuf,
        /// Number of sampled configurations.
        #[arg(long, default_value_t = 5000)]
        samples: usize,
        /// Random seed (the sampling is reproducible).
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Output directory (created if missing).
        #[arg(long)]
        out: PathBuf,
    },
    /// Drive a robot: the closed loop on a live camera stream and tendon
    /// motors (Dynamixel Protocol 2.0, or `--hardware sim`), safe by default.
    Run(run::RunArgs),
    /// Record the straight-pose zero offsets of the tendon motors.
    Calibrate(calibrate::CalibrateArgs),
    /// Tendon hardware utilities.
    #[command(subcommand)]
    Hardware(hardware::HardwareCommand),
}

/// Run a parsed command line; the exit code of the process.
pub fn main_with(cli: Cli) -> ExitCode {
    let result = match cli.command {
        Command::Check { config } => check::run(&config),
        Command::Fk { config, q, json } => fk::run(&config, &q, json),
        Command::Workspace {
            config,
            samples,
            seed,
            out,
        } => workspace::run(&config, samples, seed, &out),
        Command::Plan {
            config,
            window,
            solver,
            json,
        } => plan::run(&config, &window, solver.as_deref(), json),
        Command::Filter {
            config,
            landmarks,
            json,
            out,
        } => filter::run(&config, &landmarks, json, out.as_deref()),
        Command::Simulate {
            config,
            scenario,
            solver,
            seed,
            duration_scale,
            json,
            out,
            record,
        } => simulate::run(
            &config,
            &scenario,
            solver.as_deref(),
            seed,
            duration_scale,
            json,
            out.as_deref(),
            record.as_deref(),
        ),
        Command::Run(a) => run::run(&a),
        Command::Calibrate(a) => calibrate::run(&a),
        Command::Hardware(c) => hardware::run(c),
        Command::Replay {
            recording,
            solver,
            json,
            record,
        } => replay::run(&recording, solver.as_deref(), json, record.as_deref()),
        Command::Report { recording, out } => report::run(&recording, &out),
    };
    // (Buffered output still waiting: a closed pipe shows here.)
    let result = result.and_then(|()| std::io::stdout().flush().map_err(stdout_error));
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(message) if message == STDOUT_CLOSED => ExitCode::from(EXIT_STDOUT_CLOSED),
        Err(message) => {
            errln!("error: {message}");
            ExitCode::from(2)
        }
    }
}

pub(crate) type CliResult = Result<(), String>;

pub(crate) fn load(path: &Path) -> Result<Config, String> {
    Config::load(path).map_err(|e| e.to_string())
}
