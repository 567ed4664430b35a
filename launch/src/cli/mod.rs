//! The command line: clap types, turned into typed options in one place.
//!
//! - `args`: the clap types ([`Cli`], its subcommands and flags) and the
//!   value parsers.
//! - `internal`: the hidden subcommands, each one process of a run (the
//!   world, a reservation manager, an agent).
//!
//! This module dispatches: it parses the command line, runs the
//! subcommand and maps its result to the process's exit code.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use clap::Parser;
use etiquette_common::consensus::Policy;
use etiquette_common::run::ClockMode;
use etiquette_common::solver::Method;

use crate::bus::{self, BusMode};
use crate::run::{run, FaultOverrides, Finished, RunOptions, Security};
use crate::security::RunSecurity;
use crate::solve::{solve_file, SolveOptions};
use crate::sweep::{sweep, SweepOptions};

mod args;
mod internal;

pub use args::Cli;
use args::{Command, MethodArg, ModeArg};

/// Exit code: a bad input (scenario, snapshot, flag) or a process failure.
pub const EXIT_BAD_INPUT: u8 = 2;

/// `print!` to a stdout that may have been closed (`etiquette run … | head
/// -1`): what was to be printed is lost, nothing else — the run's record
/// is already on disk — where `print!` would panic.
macro_rules! say {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = write!(std::io::stdout(), $($arg)*);
    }};
}

/// `println!`, as [`say!`].
macro_rules! sayln {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stdout(), $($arg)*);
    }};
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
                    say!("{}", out.stdout);
                    ExitCode::from(if out.solved { 0 } else { 1 })
                }
                Err(msg) => fail(msg),
            }
        }
        Command::Run {
            scenario,
            seed,
            mode,
            policy,
            listen,
            connect,
            insecure,
            observer,
            credentials,
            out,
            shard,
            run_id,
            faults,
            drivers,
            drain,
            agent_timeout_s,
            mcap,
        } => {
            init_tracing();
            let opts = RunOptions {
                scenario,
                seed,
                mode: match mode {
                    ModeArg::Lockstep => ClockMode::Lockstep,
                    ModeArg::Realtime => ClockMode::Realtime,
                },
                policy: policy.into(),
                listen,
                connect,
                out,
                faults: faults.overrides(),
                agent_timeout: Duration::from_secs_f64(agent_timeout_s),
                progress: true,
                drivers: drivers.overrides(),
                drain_s: drain.drain_s,
                security: match (insecure, credentials) {
                    (true, _) => Security::Insecure,
                    (false, Some(dir)) => Security::Given(dir),
                    (false, None) => Security::Secured { observer },
                },
                shard,
                run_id,
            };
            let rt = match runtime(2) {
                Ok(rt) => rt,
                Err(e) => return fail(e),
            };
            match rt.block_on(run(opts, interrupted())) {
                Ok(Finished::Part(p)) => {
                    sayln!(
                        "shard {}/{}: {} agents ran; {} record files sent to shard 0, which judges the run",
                        p.shard.index,
                        p.shard.count,
                        p.agents,
                        p.files
                    );
                    sayln!("run directory: {}", p.run_dir.display());
                    if p.failures.is_empty() {
                        ExitCode::SUCCESS
                    } else {
                        fail(format!("process failure: {}", p.failures.join("; ")))
                    }
                }
                Ok(Finished::Run(out)) => {
                    sayln!("{}", crate::outcome::verdict(&out.summary));
                    sayln!("run directory: {}", out.run_dir.display());
                    // Like the report, the MCAP file is a view of the
                    // record: failing to write it is said, the verdict stands.
                    if let Some(path) = mcap {
                        match crate::report::RunRecord::read_with_faults(&out.run_dir)
                            .and_then(|rec| crate::mcap_export::write_mcap(&rec, &path))
                        {
                            Ok(()) => sayln!("mcap: {}", path.display()),
                            Err(e) => eprintln!("error: cannot write the MCAP file: {e}"),
                        }
                    }
                    if !out.failures.is_empty() {
                        // the record and the verdict stand; the process
                        // failure decides the exit code
                        return fail(format!("process failure: {}", out.failures.join("; ")));
                    }
                    ExitCode::from(out.outcome().exit_code())
                }
                Err(e) => fail(e),
            }
        }
        Command::Router {
            listen,
            connect,
            credentials,
            host,
        } => {
            init_tracing();
            let rt = match runtime(2) {
                Ok(rt) => rt,
                Err(e) => return fail(e),
            };
            let result = rt.block_on(async move {
                let mode = BusMode::Router {
                    listen: listen.clone(),
                    connect,
                };
                let mut config = bus::config(&mode)?;
                let secured = match &credentials {
                    Some(dir) => {
                        let s =
                            RunSecurity::load(dir).map_err(|e| format!("--credentials: {e}"))?;
                        // its own credential first: the dictionary goes
                        // into the same object
                        bus::authenticate(&mut config, &s.router)?;
                        bus::guard(&mut config, &s.dictionary, &s.acl)?;
                        let i = host.unwrap_or(0);
                        let id = s.router_ids.get(i).ok_or_else(|| {
                            format!(
                                "--host {i}: the credentials in {} name {} routers",
                                dir.display(),
                                s.router_ids.len()
                            )
                        })?;
                        config
                            .insert_json5("id", &format!("\"{id}\""))
                            .map_err(|e| format!("zenoh config id = {id}: {e}"))?;
                        " (secured)"
                    }
                    None => "",
                };
                let session = bus::open_config(config).await?;
                sayln!("router listening on {}{secured}", listen.join(" "));
                interrupted().await;
                session.close().await.map_err(|e| e.to_string())
            });
            match result {
                Ok(()) => ExitCode::SUCCESS,
                Err(e) => fail(e),
            }
        }
        Command::Credentials {
            scenario,
            seed,
            run_id,
            out,
            observer,
            hosts,
            policy,
        } => match crate::security::draw_for_run(
            &scenario,
            seed,
            &run_id,
            &out,
            observer,
            hosts,
            policy.into(),
        ) {
            Ok(users) => {
                sayln!(
                    "credentials for run {run_id}: {users} users in {} (0600); give {} to every host's `etiquette router --credentials` and `etiquette run --credentials`",
                    out.join("dictionary").display(),
                    out.display()
                );
                ExitCode::SUCCESS
            }
            Err(e) => fail(e),
        },
        Command::Report { dir, mcap } => match crate::report::report_dir(&dir, mcap.as_deref()) {
            Ok(w) => {
                sayln!("report: {}", w.page.display());
                if let Some(m) = w.mcap {
                    sayln!("mcap: {}", m.display());
                }
                ExitCode::SUCCESS
            }
            Err(e) => fail(e),
        },
        Command::Sweep {
            scenario,
            drop,
            delay,
            seeds,
            jobs,
            out,
            policy,
            agent_timeout_s,
            jitter,
            reorder,
            duplicate,
            drivers,
            drain,
            insecure,
        } => {
            init_tracing_quiet();
            let name = scenario
                .file_stem()
                .map_or("sweep".into(), |s| s.to_string_lossy().into_owned());
            let opts = SweepOptions {
                out: out.unwrap_or_else(|| PathBuf::from("sweeps").join(name)),
                scenario,
                drops: drop,
                delays: delay,
                seeds,
                jobs: jobs
                    .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get())),
                policies: dedup(policy.into_iter().map(Policy::from)),
                faults: FaultOverrides {
                    jitter,
                    reorder,
                    duplicate,
                    ..FaultOverrides::default()
                },
                agent_timeout: Duration::from_secs_f64(agent_timeout_s),
                drivers: drivers.overrides(),
                drain_s: drain.drain_s,
                insecure,
            };
            let rt = match runtime(2) {
                Ok(rt) => rt,
                Err(e) => return fail(e),
            };
            match rt.block_on(sweep(opts, interrupted())) {
                Ok(out) => {
                    let t = out.tally();
                    match std::fs::read_to_string(&out.md) {
                        Ok(md) => say!("{md}"),
                        Err(e) => eprintln!("cannot read {}: {e}", out.md.display()),
                    }
                    sayln!(
                        "sweep: {} runs, {} with violations, {} stuck, {} failed as processes; {} and {}",
                        out.cells.len(),
                        t.unsafe_runs,
                        t.stuck,
                        t.process_failures,
                        out.csv.display(),
                        out.md.display()
                    );
                    ExitCode::from(t.exit_code())
                }
                Err(e) => fail(e),
            }
        }
        Command::World {
            run_dir,
            connect,
            agent_timeout_s,
        } => internal::world(run_dir, connect, agent_timeout_s),
        Command::Manager {
            run_dir,
            connect,
            junction,
        } => internal::manager(run_dir, connect, junction),
        Command::Agent {
            run_dir,
            connect,
            id,
            xi,
        } => internal::agent(run_dir, connect, id, xi),
    }
}

/// zenoh's API logs its whole configuration at debug level (`Config:
/// {..}`, the usrpwd password in clear) and at trace when it scouts: held
/// at warn whatever `RUST_LOG` says, so that no log holds a credential.
const NO_CONFIG_IN_LOGS: &str = "zenoh::api=warn";

/// Warnings only: a sweep's progress lines are what a person reads.
fn init_tracing_quiet() {
    init_tracing_with("warn,zenoh=error,zenoh::net::routing::hat=off");
}

fn init_tracing() {
    init_tracing_with("info,zenoh=warn,zenoh::net::routing::hat=off");
}

/// Logs to stderr at `default` unless `RUST_LOG` says otherwise, never
/// zenoh's configuration.
fn init_tracing_with(default: &str) {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default));
    let filter = filter.add_directive(NO_CONFIG_IN_LOGS.parse().expect("a valid directive"));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(false)
        .try_init();
}

fn runtime(threads: usize) -> Result<tokio::runtime::Runtime, String> {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(threads)
        .enable_all()
        .build()
        .map_err(|e| format!("cannot start the async runtime: {e}"))
}

async fn ctrl_c() {
    if tokio::signal::ctrl_c().await.is_err() {
        std::future::pending::<()>().await;
    }
}

/// Ctrl-C or SIGTERM, the way a service is stopped.
async fn interrupted() {
    use tokio::signal::unix::{signal, SignalKind};
    match signal(SignalKind::terminate()) {
        Ok(mut term) => {
            tokio::select! {
                () = ctrl_c() => {}
                _ = term.recv() => {}
            }
        }
        Err(_) => ctrl_c().await,
    }
}

fn fail(msg: impl std::fmt::Display) -> ExitCode {
    eprintln!("error: {msg}");
    ExitCode::from(EXIT_BAD_INPUT)
}

/// `items` in their first order, each once.
fn dedup<T: PartialEq>(items: impl IntoIterator<Item = T>) -> Vec<T> {
    let mut out = Vec::new();
    for x in items {
        if !out.contains(&x) {
            out.push(x);
        }
    }
    out
}
