//! The command line as clap sees it: the subcommands, their flags, and
//! the value parsers that check each flag once, naming the allowed range.

use std::path::PathBuf;

use clap::{Parser, Subcommand, ValueEnum};
use etiquette_common::consensus::Policy;
use etiquette_common::faults::{Burst, Crash, Partition};
use etiquette_common::VehicleId;

use crate::run::{DriverOverrides, FaultOverrides, Shard};
use crate::security::Credential;
use crate::sweep::parse_seeds;

/// Etiquette: least-action consensus at junctions without right-of-way rules.
#[derive(Debug, Parser)]
#[command(name = "etiquette", version, about)]
pub struct Cli {
    #[command(subcommand)]
    pub(super) command: Command,
}

#[derive(Debug, Subcommand)]
pub(super) enum Command {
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
        #[command(flatten)]
        drain: DrainArgs,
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
        #[command(flatten)]
        drain: DrainArgs,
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

/// How long `run` and `sweep` (every cell) go on after the arrivals end;
/// overrides the scenario's `drain_s`.
#[derive(clap::Args, Debug, Clone, Copy, Default)]
pub(super) struct DrainArgs {
    /// Simulated seconds after the last arrival before the run ends:
    /// `drain_s` (a longer drain tells a slow run from a stuck one).
    #[arg(long, value_name = "S", value_parser = parse_finite)]
    pub(super) drain_s: Option<f64>,
}

/// Driver flags of `run` and `sweep` (every cell); each overrides the
/// scenario's `[drivers]`.
#[derive(clap::Args, Debug, Clone, Copy, Default)]
pub(super) struct DriverArgs {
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
    pub(super) fn overrides(self) -> DriverOverrides {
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
pub(super) struct FaultArgs {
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
    pub(super) fn overrides(&self) -> FaultOverrides {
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

fn parse_shard(s: &str) -> Result<Shard, String> {
    Shard::parse(s)
}

fn parse_credential(s: &str) -> Result<Credential, String> {
    Credential::parse(s)
}

#[derive(Debug, Clone, Copy, ValueEnum)]
pub(super) enum ModeArg {
    /// Wait for every agent each tick: reproducible bit for bit.
    Lockstep,
    /// Tick at wall-clock rate with the latest commands.
    Realtime,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
pub(super) enum PolicyArg {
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

#[derive(Debug, Clone, Copy, ValueEnum)]
pub(super) enum MethodArg {
    /// Dynamic program over subsets (exact, fast).
    Dp,
    /// Enumerate every order (the reference).
    Brute,
}
