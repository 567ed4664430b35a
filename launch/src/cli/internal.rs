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

/// `etiquette world`: the world process of a run.
pub(super) fn world(run_dir: PathBuf, connect: Vec<String>, agent_timeout_s: f64) -> ExitCode {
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

/// `etiquette manager`: a junction's reservation manager (`--policy reservation`).
pub(super) fn manager(run_dir: PathBuf, connect: Vec<String>, junction: usize) -> ExitCode {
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

/// `etiquette agent`: one vehicle's agent process.
pub(super) fn agent(
    run_dir: PathBuf,
    connect: Vec<String>,
    id: String,
    xi: Option<f64>,
) -> ExitCode {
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
