//! The command line: clap types, turned into typed options in one place.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand, ValueEnum};
use etiquette_common::solver::Method;

use crate::solve::{solve_file, SolveOptions};

/// Exit code: a bad input (scenario, snapshot, flag) or a process failure.
pub const EXIT_BAD_INPUT: u8 = 2;

/// Etiquette: least-action consensus at junctions without right-of-way rules.
#[derive(Debug, Parser)]
#[command(name = "etiquette", version, about)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Solve one snapshot: the least-action priority order of the vehicles
    /// approaching one conflict point. Exit 0 solved, 1 no feasible order,
    /// 2 bad input.
    Solve {
        /// The snapshot (`.json`, or `.toml`).
        snapshot: PathBuf,
        /// Print exactly one JSON object on stdout.
        #[arg(long)]
        json: bool,
        /// The solver.
        #[arg(long, value_enum, default_value_t = MethodArg::Dp)]
        method: MethodArg,
        /// Also list every lane-consistent order with its cost (brute force).
        #[arg(long)]
        all_orders: bool,
    },
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum MethodArg {
    /// Dynamic program over subsets (exact, fast).
    Dp,
    /// Enumerate every order (the reference).
    Brute,
}

/// Parses the command line and runs the subcommand; the process's exit code.
pub fn main_entry() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            let code = if e.use_stderr() { EXIT_BAD_INPUT } else { 0 };
            let _ = e.print();
            return ExitCode::from(code);
        }
    };
    match cli.command {
        Command::Solve {
            snapshot,
            json,
            method,
            all_orders,
        } => {
            let method = match method {
                MethodArg::Dp => Method::Dp,
                MethodArg::Brute => Method::Brute,
            };
            match solve_file(
                &snapshot,
                SolveOptions {
                    json,
                    method,
                    all_orders,
                },
            ) {
                Ok(out) => {
                    print!("{}", out.stdout);
                    ExitCode::from(if out.solved { 0 } else { 1 })
                }
                Err(msg) => {
                    eprintln!("error: {msg}");
                    ExitCode::from(EXIT_BAD_INPUT)
                }
            }
        }
    }
}
