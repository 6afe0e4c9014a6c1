//! `robot`: plan on a known map, simulate the AGV in a world, run the benchmark suites, print the
//! configuration.

#[macro_use]
extern crate robot;

mod bench;
mod maps;
mod mav;
mod plan;
mod plot;
mod sim;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use models::config::Config;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// agvnav's robot binary.
#[derive(Parser, Debug)]
#[command(
    name = "robot",
    version,
    about = "agvnav: navigation of a differential-drive AGV in unknown places",
    after_help = "Exit status: 0 done; 1 the goal was not reached (sim: trapped, collided or out \
                  of time) or, for plan, no path or a scenario off its expected length; 2 bad \
                  input or a set-up error (a file, a port); 141 the output closed."
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Plan on a known map (the paper's section 3) and print the path length and cost.
    Plan(plan::PlanArgs),
    /// Run the robot in a simulated world until it reaches the goal, is trapped or collides.
    Sim(sim::SimArgs),
    /// Drive the AGV: the navigator on the serial board, goals and telemetry over the ground link.
    Run(mav::RunArgs),
    /// The virtual motor-and-sonar board (the plant behind MAVLink) on a pseudo-terminal.
    Board(mav::BoardArgs),
    /// Run the scenario suites (BARN, traps, clutter, MovingAI cuts) for every planner, with metrics.
    Bench(bench::BenchArgs),
    /// Print the effective configuration as TOML, `[runtime]` included (the defaults when no
    /// file is given).
    Config {
        /// Configuration file (TOML).
        #[arg(long)]
        config: Option<PathBuf>,
    },
}

/// Reads and checks a configuration file, or the defaults: the navigator's configuration and
/// the robot runtime's settings (its optional `[runtime]` table).
pub fn load_all(path: Option<&Path>) -> Result<(Config, robot::params::RuntimeParams)> {
    let Some(path) = path else {
        return Ok((Config::default(), robot::params::RuntimeParams::default()));
    };
    let text = maps::read_text(path, "configuration file", maps::MAX_CONFIG_BYTES)?;
    // The [runtime] table belongs to the robot runtime; the navigator takes the rest. Either
    // part's errors name the line of the file.
    robot::params::parse_config(&text)
        .map_err(anyhow::Error::msg)
        .with_context(|| format!("in configuration file {}", path.display()))
}

/// [`load_all`], with the control rate `rate` when one was given (`--rate`) in place of the
/// file's `[runtime] control_rate_hz`.
pub fn load_all_at_rate(
    path: Option<&Path>,
    rate: Option<f64>,
) -> Result<(Config, robot::params::RuntimeParams)> {
    let (cfg, rt) = load_all(path)?;
    let control_rate_hz = rate.unwrap_or(rt.control_rate_hz);
    Ok((
        cfg,
        robot::params::RuntimeParams {
            control_rate_hz,
            ..rt
        },
    ))
}

/// The navigator's configuration from a file, or the defaults (see [`load_all`]).
pub fn load_config(path: Option<&Path>) -> Result<Config> {
    load_all(path).map(|(cfg, _)| cfg)
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Plan(args) => plan::run(&args),
        Command::Sim(args) => sim::run(&args),
        Command::Run(args) => mav::run(&args),
        Command::Board(args) => mav::board(&args),
        Command::Bench(args) => bench::run(&args),
        Command::Config { config } => load_all(config.as_deref()).and_then(|(c, rt)| {
            // The navigator's keys, then the runtime's `[runtime]` table: the whole file
            // `--config` takes, so that an edited copy loses nothing.
            let mut runtime = toml::Table::new();
            runtime.insert("runtime".into(), toml::Value::try_from(&rt)?);
            outln!(
                "{}\n\n{}",
                c.to_toml().trim_end(),
                toml::to_string(&runtime)?.trim_end()
            );
            Ok(ExitCode::SUCCESS)
        }),
    };
    match result {
        Ok(code) => code,
        // A log or results piped to a reader that went away: quietly, as for standard output.
        Err(e) if robot::files::output_closed(&e) => {
            ExitCode::from(robot::console::CLOSED_OUTPUT_STATUS as u8)
        }
        Err(e) => {
            errln!("error: {e:#}");
            ExitCode::from(2)
        }
    }
}
