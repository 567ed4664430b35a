//! The hidden subcommands that are one process of a run: the launcher
//! spawns `etiquette world`, `etiquette manager` and `etiquette agent`
//! with the run directory and the bus to reach; each reads the manifest
//! there and runs until its part of the run is over.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use etiquette_common::run::Manifest;
use etiquette_common::VehicleId;

use super::{ctrl_c, fail, init_tracing, interrupted, runtime};
use crate::bus;
use crate::security::Credential;

/// One process of a run: reads the manifest in `run_dir`, opens its
/// client session on `connect` with the credential in its environment,
/// runs `part` on a runtime of `threads` workers, and closes the session.
fn one_process<F, Fut, E>(
    run_dir: PathBuf,
    connect: Vec<String>,
    threads: usize,
    part: F,
) -> ExitCode
where
    F: FnOnce(Manifest, PathBuf, zenoh::Session) -> Fut,
    Fut: std::future::Future<Output = Result<(), E>>,
    E: std::fmt::Display,
{
    init_tracing();
    let manifest = match read_manifest(&run_dir) {
        Ok(m) => m,
        Err(e) => return fail(e),
    };
    let rt = match runtime(threads) {
        Ok(rt) => rt,
        Err(e) => return fail(e),
    };
    let result = rt.block_on(async move {
        let credential = Credential::from_env()?;
        let session = bus::open_client(connect, credential.as_ref()).await?;
        let r = part(manifest, run_dir, session.clone())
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

/// `etiquette world`: the world process of a run.
pub(super) fn world(run_dir: PathBuf, connect: Vec<String>, agent_timeout_s: f64) -> ExitCode {
    one_process(
        run_dir,
        connect,
        2,
        |manifest, run_dir, session| async move {
            let cfg = etiquette_world::WorldConfig {
                manifest,
                run_dir,
                agent_timeout: Duration::from_secs_f64(agent_timeout_s),
            };
            etiquette_world::run(cfg, session, ctrl_c())
                .await
                .map(|_| ())
        },
    )
}

/// `etiquette manager`: a junction's reservation manager (`--policy reservation`).
pub(super) fn manager(run_dir: PathBuf, connect: Vec<String>, junction: usize) -> ExitCode {
    one_process(
        run_dir,
        connect,
        1,
        |manifest, run_dir, session| async move {
            let cfg = etiquette_world::ManagerConfig {
                manifest,
                junction,
                run_dir,
            };
            etiquette_world::run_manager(cfg, session, interrupted()).await
        },
    )
}

/// `etiquette agent`: one vehicle's agent process.
pub(super) fn agent(
    run_dir: PathBuf,
    connect: Vec<String>,
    id: String,
    xi: Option<f64>,
) -> ExitCode {
    one_process(
        run_dir,
        connect,
        1,
        |manifest, run_dir, session| async move {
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
            etiquette_agent::run(cfg, session, ctrl_c()).await
        },
    )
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
