//! The command line: clap types, turned into typed options in one place.

use std::path::PathBuf;
use std::process::ExitCode;

use std::time::Duration;

use clap::{Parser, Subcommand, ValueEnum};
use etiquette_common::consensus::Policy;
use etiquette_common::faults::{Burst, Crash, Partition};
use etiquette_common::run::{ClockMode, Manifest};
use etiquette_common::solver::Method;
use etiquette_common::VehicleId;

use crate::bus::{self, BusMode};
use crate::run::{run, DriverOverrides, FaultOverrides, Finished, RunOptions, Security, Shard};
use crate::security::{Credential, RunSecurity};
use crate::solve::{solve_file, SolveOptions};
use crate::sweep::{parse_seeds, sweep, SweepOptions};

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
    /// Run a scenario as processes: a world and one agent per vehicle over
    /// zenoh, and print the verdict. Exit 0 ok (safe, every vehicle left,
    /// agreed at every tick), 1 unsafe (a separation violation), 3 stuck
    /// (traffic stood still or no vehicle left for a long time), 4
    /// saturated (still queued when the drain ended), 5 lost (an agent
    /// lost, or vehicles blocked behind one), 6 disagreed (pairwise
    /// agreement below 1); the first that applies in that order: unsafe,
    /// stuck, lost, saturated, disagreed. 2 bad input or a process failure
    /// (an agent that died on its own: after the verdict and the record).
    Run {
        /// The scenario (TOML).
        scenario: PathBuf,
        /// Seed for the demand (default: the scenario's).
        #[arg(long)]
        seed: Option<u64>,
        /// Clock mode.
        #[arg(long, value_enum, default_value_t = ModeArg::Lockstep)]
        mode: ModeArg,
        /// The agents' ordering policy.
        #[arg(long, value_enum, default_value_t = PolicyArg::LeastAction)]
        policy: PolicyArg,
        /// Endpoint for the embedded router (default: a free port on 127.0.0.1).
        #[arg(long, value_name = "ENDPOINT")]
        listen: Option<String>,
        /// External zenoh routers to use instead of the embedded one (needs
        /// --insecure: the launcher secures only its own router).
        #[arg(long, value_name = "ENDPOINT")]
        connect: Vec<String>,
        /// An open bus: anyone who reaches the router may publish anything.
        /// By default a run is secured: every process has its own
        /// credential and may speak only as itself.
        #[arg(long)]
        insecure: bool,
        /// The credential an outside tool attaches with: it may hear
        /// everything of the run and publish nothing. Default: a generated
        /// one, printed once and written to <run dir>/bus/observer (0600).
        #[arg(long, value_name = "USER:PASSWORD", value_parser = parse_credential, conflicts_with = "insecure")]
        observer: Option<Credential>,
        /// A secured run on external routers (--connect): the credentials
        /// `etiquette credentials` drew for it, which its routers were
        /// opened with (`etiquette router --credentials`).
        #[arg(long, value_name = "DIR", conflicts_with_all = ["insecure", "observer"])]
        credentials: Option<PathBuf>,
        /// Run directory (default: runs/<scenario>-<seed>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// One part of a run over several hosts: shard I of N runs the
        /// vehicles of its block of entry lanes, shard 0 also the world and
        /// the verdict. Needs --run-id and --connect (this host's router,
        /// linked to the other hosts' routers).
        #[arg(long, value_name = "I/N", value_parser = parse_shard, requires = "run_id")]
        shard: Option<Shard>,
        /// The run's key prefix: the same on every shard of one run.
        #[arg(long, value_name = "ID")]
        run_id: Option<String>,
        #[command(flatten)]
        faults: Box<FaultArgs>,
        #[command(flatten)]
        drivers: DriverArgs,
        /// Wall-clock seconds to wait for an agent: for its command before declaring
        /// it unresponsive; for its liveliness token before its vehicle enters lost.
        #[arg(long, default_value_t = 10.0, value_parser = parse_timeout)]
        agent_timeout_s: f64,
        /// Also write the run as an MCAP file (for Foxglove).
        #[arg(long, value_name = "FILE")]
        mcap: Option<PathBuf>,
    },
    /// Run a grid of beacon drop × delay settings over a range of seeds,
    /// every cell a real multi-process run; writes sweep.csv and sweep.md.
    /// Exit 2 on bad input or a run that failed as a process, else 1 on
    /// any violation, else 3 on any stuck run, else 0 (saturated, lost,
    /// disagreed runs are figures of the table, not failures).
    Sweep {
        /// The scenario (TOML); its other [faults] apply to every cell.
        scenario: PathBuf,
        /// Drop probabilities, comma-separated.
        #[arg(long, value_delimiter = ',', value_parser = parse_probability, default_value = "0")]
        drop: Vec<f64>,
        /// Delays in ticks, comma-separated.
        #[arg(long, value_delimiter = ',', value_parser = parse_delay, default_value = "0")]
        delay: Vec<f64>,
        /// Seeds, as A..B (inclusive).
        #[arg(long, value_parser = parse_seeds, default_value = "1..5")]
        seeds: (u64, u64),
        /// Cells run at once (default: the number of cores).
        #[arg(long)]
        jobs: Option<usize>,
        /// Output directory (default: sweeps/<scenario>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// The policies, side by side in every cell (comma-separated).
        #[arg(
            long,
            value_enum,
            value_delimiter = ',',
            default_value = "least-action"
        )]
        policy: Vec<PolicyArg>,
        /// Wall-clock seconds to wait for an agent: for its command before declaring
        /// it unresponsive; for its liveliness token before its vehicle enters lost.
        #[arg(long, default_value_t = 10.0, value_parser = parse_timeout)]
        agent_timeout_s: f64,
        /// Uniform extra beacon delay in 0..=N ticks, in every cell.
        #[arg(long, value_name = "N", value_parser = parse_delay)]
        jitter: Option<f64>,
        /// Probability that a beacon is held back behind the next one, in every cell.
        #[arg(long, value_name = "P", value_parser = parse_probability)]
        reorder: Option<f64>,
        /// Probability that a beacon is delivered twice, in every cell.
        #[arg(long, value_name = "P", value_parser = parse_probability)]
        duplicate: Option<f64>,
        #[command(flatten)]
        drivers: DriverArgs,
        /// Every run on an open bus instead of a secured one.
        #[arg(long)]
        insecure: bool,
    },
    /// Run a zenoh router: the one a run's processes reach across hosts,
    /// each host's router linked to the others (`--connect`). Multicast
    /// scouting is off and the session limits are raised (10 000 sessions,
    /// 10 000 pending). Prints `router listening on ENDPOINT...` once it
    /// listens; runs until interrupted (Ctrl-C or SIGTERM). Exit 0
    /// interrupted, 2 a bad endpoint or a port already taken.
    Router {
        /// Endpoints to listen on; name an interface's address to be
        /// reachable from other hosts.
        #[arg(long, value_name = "ENDPOINT", default_value = "tcp/127.0.0.1:7447")]
        listen: Vec<String>,
        /// Other routers to link to (listing a link on one side is enough).
        #[arg(long, value_name = "ENDPOINT")]
        connect: Vec<String>,
        /// Secured for one run: admit only the users of DIR/dictionary,
        /// judge every link by DIR/acl.json, and link to other routers as
        /// the run's `router` user (`etiquette credentials` writes DIR).
        #[arg(long, value_name = "DIR", requires = "host")]
        credentials: Option<PathBuf>,
        /// Which host's router this is (0, 1, …: its zenoh id is the
        /// run's I-th router id, by which the routers it links to know it).
        #[arg(long, value_name = "I")]
        host: Option<usize>,
    },
    /// Draw the credentials of one secured run over several hosts: a user
    /// and password per process (the world, each vehicle, each shard's
    /// launcher, the routers, an observer) and the access list, into DIR
    /// (the dictionary and the observer's file 0600). Give DIR to every
    /// host's `etiquette router --credentials` and `etiquette run
    /// --credentials` (copy it as a secret). Exit 0 written, 2 bad input.
    Credentials {
        /// The scenario (TOML).
        scenario: PathBuf,
        /// Seed for the demand (default: the scenario's).
        #[arg(long)]
        seed: Option<u64>,
        /// The run's key prefix, as every shard gets it.
        #[arg(long, value_name = "ID")]
        run_id: String,
        /// Where to write them.
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
        /// The observer's credential (default: generated).
        #[arg(long, value_name = "USER:PASSWORD", value_parser = parse_credential)]
        observer: Option<Credential>,
        /// How many hosts (routers) the run spans.
        #[arg(long, value_name = "N", default_value_t = 3)]
        hosts: usize,
        /// The run's ordering policy (a control policy's vehicles may also
        /// say their decisions).
        #[arg(long, value_enum, default_value_t = PolicyArg::LeastAction)]
        policy: PolicyArg,
    },
    /// Write report.html for a run directory (sweep.html for a sweep
    /// directory, one with sweep.csv). Exit 0 written, 2 bad input.
    Report {
        /// The run (or sweep) directory.
        dir: PathBuf,
        /// Also write the run as an MCAP file (for Foxglove).
        #[arg(long, value_name = "FILE")]
        mcap: Option<PathBuf>,
    },
    /// (internal) The world process of a run.
    #[command(hide = true)]
    World {
        #[arg(long)]
        run_dir: PathBuf,
        #[arg(long, required = true)]
        connect: Vec<String>,
        #[arg(long, default_value_t = 10.0, value_parser = parse_timeout)]
        agent_timeout_s: f64,
    },
    /// (internal) A junction's reservation manager (`--policy reservation`).
    #[command(hide = true)]
    Manager {
        #[arg(long)]
        run_dir: PathBuf,
        #[arg(long, required = true)]
        connect: Vec<String>,
        #[arg(long)]
        junction: usize,
    },
    /// (internal) One vehicle's agent process.
    #[command(hide = true)]
    Agent {
        #[arg(long)]
        run_dir: PathBuf,
        #[arg(long, required = true)]
        connect: Vec<String>,
        #[arg(long)]
        id: String,
        /// Its driver's private slack ξ (default: the population's mean).
        #[arg(long, allow_hyphen_values = true, value_parser = parse_finite)]
        xi: Option<f64>,
    },
}

/// Driver flags of `run` and `sweep` (every cell); each overrides the
/// scenario's `[drivers]`.
#[derive(clap::Args, Debug, Clone, Copy, Default)]
struct DriverArgs {
    /// Spread (sd) of the drivers' private slack ξ around the population
    /// mean: `drivers.xi_sd`.
    #[arg(long, value_name = "SD", value_parser = parse_finite)]
    xi_sd: Option<f64>,
    /// How fast (per s in the network) every driver's slack grows:
    /// `drivers.impatience_per_s`.
    #[arg(long, value_name = "PER_S", value_parser = parse_finite)]
    impatience: Option<f64>,
}

impl DriverArgs {
    fn overrides(self) -> DriverOverrides {
        DriverOverrides {
            xi_sd: self.xi_sd,
            impatience_per_s: self.impatience,
        }
    }
}

fn parse_finite(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(x) if x.is_finite() => Ok(x),
        _ => Err(format!("{s:?}: allowed a finite number")),
    }
}

/// Fault flags of `run` (and `sweep`); each overrides the scenario's
/// `[faults]` (partitions and crashes are added).
#[derive(clap::Args, Debug, Clone, Default)]
struct FaultArgs {
    /// Probability that a beacon is lost, per receiving agent.
    #[arg(long, value_name = "P", value_parser = parse_probability)]
    drop: Option<f64>,
    /// Fixed beacon delay: ticks in lockstep, ms in realtime.
    #[arg(long, value_name = "N", value_parser = parse_delay)]
    delay: Option<f64>,
    /// Uniform extra delay in 0..=N, same unit as --delay.
    #[arg(long, value_name = "N", value_parser = parse_delay)]
    jitter: Option<f64>,
    /// Probability that a beacon is delivered twice.
    #[arg(long, value_name = "P", value_parser = parse_probability)]
    duplicate: Option<f64>,
    /// Probability that a beacon is held back behind the next one.
    #[arg(long, value_name = "P", value_parser = parse_probability)]
    reorder: Option<f64>,
    /// Gilbert–Elliott burst loss: ENTER,LEAVE,LOSS probabilities.
    #[arg(long, value_name = "ENTER,LEAVE,LOSS", value_parser = parse_burst)]
    burst: Option<Burst>,
    /// Partition vehicles for an interval: ID[,ID...]@FROM..UNTIL (s; repeatable).
    #[arg(long, value_name = "IDS@FROM..UNTIL", value_parser = parse_partition)]
    partition: Vec<Partition>,
    /// SIGKILL an agent at a simulated time, as ID@SECONDS (repeatable).
    #[arg(long, value_name = "ID@SECONDS", value_parser = parse_crash)]
    crash: Vec<Crash>,
}

impl FaultArgs {
    fn overrides(&self) -> FaultOverrides {
        FaultOverrides {
            drop: self.drop,
            delay: self.delay,
            jitter: self.jitter,
            duplicate: self.duplicate,
            reorder: self.reorder,
            burst: self.burst,
            partition: self.partition.clone(),
            crash: self.crash.clone(),
        }
    }
}

fn parse_probability(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(p) if (0.0..=1.0).contains(&p) => Ok(p),
        _ => Err(format!("{s:?}: allowed a probability in [0, 1]")),
    }
}

fn parse_delay(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(d) if (0.0..=1000.0).contains(&d) => Ok(d),
        _ => Err(format!("{s:?}: allowed a number in [0, 1000]")),
    }
}

fn parse_burst(s: &str) -> Result<Burst, String> {
    let parts: Vec<&str> = s.split(',').collect();
    let [enter, leave, loss] = parts[..] else {
        return Err(format!("{s:?}: expected ENTER,LEAVE,LOSS"));
    };
    Ok(Burst {
        enter: parse_probability(enter)?,
        leave: parse_probability(leave)?,
        loss: parse_probability(loss)?,
    })
}

fn parse_seconds(s: &str, whole: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(t) if t.is_finite() && t >= 0.0 => Ok(t),
        _ => Err(format!("{whole:?}: {s:?} is not a time >= 0 (s)")),
    }
}

fn parse_partition(s: &str) -> Result<Partition, String> {
    let (ids, span) = s
        .split_once('@')
        .ok_or_else(|| format!("{s:?}: expected ID[,ID...]@FROM..UNTIL"))?;
    let (from, until) = span
        .split_once("..")
        .ok_or_else(|| format!("{s:?}: expected FROM..UNTIL after '@'"))?;
    let vehicles: Vec<VehicleId> = ids
        .split(',')
        .filter(|x| !x.is_empty())
        .map(VehicleId::new)
        .collect();
    let (from_s, until_s) = (parse_seconds(from, s)?, parse_seconds(until, s)?);
    if vehicles.is_empty() || until_s < from_s {
        return Err(format!("{s:?}: expected at least one id and FROM <= UNTIL"));
    }
    Ok(Partition {
        vehicles,
        from_s,
        until_s,
    })
}

fn parse_crash(s: &str) -> Result<Crash, String> {
    let (id, t) = s
        .split_once('@')
        .ok_or_else(|| format!("{s:?}: expected ID@SECONDS"))?;
    if id.is_empty() {
        return Err(format!("{s:?}: expected a vehicle id before '@'"));
    }
    Ok(Crash {
        vehicle: VehicleId::new(id),
        at_s: parse_seconds(t, s)?,
    })
}

fn parse_timeout(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(t) if t.is_finite() && t > 0.0 && t <= 3600.0 => Ok(t),
        _ => Err(format!("{s:?}: allowed a number of seconds in (0, 3600]")),
    }
}

/// zenoh's API logs its whole configuration at debug level (`Config:
/// {..}`, the usrpwd password in clear) and at trace when it scouts: held
/// at warn whatever `RUST_LOG` says, so that no log holds a credential.
const NO_CONFIG_IN_LOGS: &str = "zenoh::api=warn";

fn parse_shard(s: &str) -> Result<Shard, String> {
    Shard::parse(s)
}

fn parse_credential(s: &str) -> Result<Credential, String> {
    Credential::parse(s)
}

/// Warnings only: a sweep's progress lines are what a person reads.
fn init_tracing_quiet() {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| {
        tracing_subscriber::EnvFilter::new("warn,zenoh=error,zenoh::net::routing::hat=off")
    });
    let filter = filter.add_directive(NO_CONFIG_IN_LOGS.parse().expect("a valid directive"));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(false)
        .try_init();
}

fn init_tracing() {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| {
        tracing_subscriber::EnvFilter::new("info,zenoh=warn,zenoh::net::routing::hat=off")
    });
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

fn read_manifest(run_dir: &std::path::Path) -> Result<Manifest, String> {
    let path = run_dir.join("manifest.json");
    let bytes = std::fs::read(&path).map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    let m: Manifest =
        serde_json::from_slice(&bytes).map_err(|e| format!("{}: {e}", path.display()))?;
    m.scenario
        .validate(&path.display().to_string())
        .map_err(|e| e.to_string())?;
    Ok(m)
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

#[derive(Debug, Clone, Copy, ValueEnum)]
enum ModeArg {
    /// Wait for every agent each tick: reproducible bit for bit.
    Lockstep,
    /// Tick at wall-clock rate with the latest commands.
    Realtime,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum PolicyArg {
    /// The least-action order (the model).
    LeastAction,
    /// First come, first served by network entry time (the baseline).
    Fcfs,
    /// Control group: least action, every decision announced; a vehicle
    /// commits only when the coupled vehicles' announcements agree.
    Announce,
    /// Control group: an intersection manager per junction grants
    /// reservations first come, first served (AIM).
    Reservation,
}

impl From<PolicyArg> for Policy {
    fn from(p: PolicyArg) -> Self {
        match p {
            PolicyArg::LeastAction => Self::LeastAction,
            PolicyArg::Fcfs => Self::Fcfs,
            PolicyArg::Announce => Self::Announce,
            PolicyArg::Reservation => Self::Reservation,
        }
    }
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

#[derive(Debug, Clone, Copy, ValueEnum)]
enum MethodArg {
    /// Dynamic program over subsets (exact, fast).
    Dp,
    /// Enumerate every order (the reference).
    Brute,
}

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
                        match crate::report::RunRecord::read(&out.run_dir)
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
        } => {
            init_tracing();
            let manifest = match read_manifest(&run_dir) {
                Ok(m) => m,
                Err(e) => return fail(e),
            };
            let rt = match runtime(2) {
                Ok(rt) => rt,
                Err(e) => return fail(e),
            };
            let result = rt.block_on(async move {
                let credential = Credential::from_env()?;
                let session = bus::open_client(connect, credential.as_ref()).await?;
                let cfg = etiquette_world::WorldConfig {
                    manifest,
                    run_dir,
                    agent_timeout: Duration::from_secs_f64(agent_timeout_s),
                };
                let r = etiquette_world::run(cfg, session.clone(), ctrl_c())
                    .await
                    .map_err(|e| e.to_string());
                let _ = session.close().await;
                r
            });
            match result {
                Ok(_) => ExitCode::SUCCESS,
                Err(e) => fail(e),
            }
        }
        Command::Manager {
            run_dir,
            connect,
            junction,
        } => {
            init_tracing();
            let manifest = match read_manifest(&run_dir) {
                Ok(m) => m,
                Err(e) => return fail(e),
            };
            let rt = match runtime(1) {
                Ok(rt) => rt,
                Err(e) => return fail(e),
            };
            let result = rt.block_on(async move {
                let credential = Credential::from_env()?;
                let session = bus::open_client(connect, credential.as_ref()).await?;
                let cfg = etiquette_world::ManagerConfig {
                    manifest,
                    junction,
                    run_dir,
                };
                let r = etiquette_world::run_manager(cfg, session.clone(), interrupted())
                    .await
                    .map_err(|e| e.to_string());
                let _ = session.close().await;
                r
            });
            match result {
                Ok(()) => ExitCode::SUCCESS,
                Err(e) => fail(e),
            }
        }
        Command::Agent {
            run_dir,
            connect,
            id,
            xi,
        } => {
            init_tracing();
            let manifest = match read_manifest(&run_dir) {
                Ok(m) => m,
                Err(e) => return fail(e),
            };
            let rt = match runtime(1) {
                Ok(rt) => rt,
                Err(e) => return fail(e),
            };
            let result = rt.block_on(async move {
                let credential = Credential::from_env()?;
                let session = bus::open_client(connect, credential.as_ref()).await?;
                let xi = xi.unwrap_or_else(|| {
                    manifest
                        .scenario
                        .drivers
                        .mean_xi(manifest.scenario.params.xi)
                });
                let cfg = etiquette_agent::AgentConfig {
                    manifest,
                    id: VehicleId::new(id),
                    run_dir,
                    xi,
                };
                let r = etiquette_agent::run(cfg, session.clone(), ctrl_c())
                    .await
                    .map_err(|e| e.to_string());
                let _ = session.close().await;
                r
            });
            match result {
                Ok(()) => ExitCode::SUCCESS,
                Err(e) => fail(e),
            }
        }
    }
}
