//! One place where bus arguments become a `zenoh::Config`.

use std::path::Path;

use zenoh::Config;

use crate::security::Credential;

/// How a process reaches the bus.
#[derive(Debug, Clone)]
pub enum BusMode {
    /// A router (the launcher's embedded one, or `etiquette router`),
    /// listening on `listen` and linked to the routers at `connect`.
    Router {
        /// Endpoints it listens on.
        listen: Vec<String>,
        /// Other routers it links to (a mesh across hosts).
        connect: Vec<String>,
    },
    /// A client of these routers.
    Client(Vec<String>),
}

/// A router's session limits: `transport/unicast/max_sessions` (zenoh's
/// default 1000, router-to-router links included) and `accept_pending`
/// (default 100, with which only 247–287 of 1000 clients opening at once
/// got in here; the rest failed, logged at trace level only). Raised as
/// rmw_zenoh does, so that a burst of agents is never refused.
pub const ROUTER_MAX_SESSIONS: u32 = 10_000;
/// See [`ROUTER_MAX_SESSIONS`].
pub const ROUTER_ACCEPT_PENDING: u32 = 10_000;

/// A zenoh configuration: multicast scouting off, loopback only unless the
/// user names other endpoints, no listening at all for clients, and a
/// router's session limits raised.
pub fn config(mode: &BusMode) -> Result<Config, String> {
    let mut c = Config::default();
    let set = |c: &mut Config, key: &str, value: String| {
        c.insert_json5(key, &value)
            .map_err(|e| format!("zenoh config {key} = {value}: {e}"))
    };
    set(&mut c, "scouting/multicast/enabled", "false".into())?;
    set(&mut c, "scouting/gossip/enabled", "false".into())?;
    match mode {
        BusMode::Router { listen, connect } => {
            set(&mut c, "mode", "\"router\"".into())?;
            set(
                &mut c,
                "listen/endpoints",
                serde_json::to_string(listen).map_err(|e| e.to_string())?,
            )?;
            set(
                &mut c,
                "connect/endpoints",
                serde_json::to_string(connect).map_err(|e| e.to_string())?,
            )?;
            set(
                &mut c,
                "transport/unicast/max_sessions",
                ROUTER_MAX_SESSIONS.to_string(),
            )?;
            set(
                &mut c,
                "transport/unicast/accept_pending",
                ROUTER_ACCEPT_PENDING.to_string(),
            )?;
        }
        BusMode::Client(connect) => {
            set(&mut c, "mode", "\"client\"".into())?;
            set(
                &mut c,
                "connect/endpoints",
                serde_json::to_string(connect).map_err(|e| e.to_string())?,
            )?;
            set(&mut c, "listen/endpoints", "[]".into())?;
        }
    }
    Ok(c)
}

/// Authenticates as `credential` (zenoh's `usrpwd`). The user and the
/// password go in as one object: inserting the user alone opens with
/// authentication silently off.
pub fn authenticate(c: &mut Config, credential: &Credential) -> Result<(), String> {
    let value = serde_json::json!({"user": credential.user, "password": credential.password()});
    c.insert_json5("transport/auth/usrpwd", &value.to_string())
        // zenoh's message could quote the value: name the user only
        .map_err(|_| {
            format!(
                "zenoh config transport/auth/usrpwd: rejected for user {}",
                credential.user
            )
        })
}

/// Makes a router admit only the users of `dictionary` (a file of
/// `user:password` lines, read once when the session opens) and judge
/// every client link by `acl` (zenoh's `access_control`).
pub fn guard(c: &mut Config, dictionary: &Path, acl: &serde_json::Value) -> Result<(), String> {
    let file =
        serde_json::to_string(&dictionary.display().to_string()).map_err(|e| e.to_string())?;
    c.insert_json5("transport/auth/usrpwd/dictionary_file", &file)
        .map_err(|e| format!("zenoh config transport/auth/usrpwd/dictionary_file = {file}: {e}"))?;
    c.insert_json5("access_control", &acl.to_string())
        .map_err(|e| format!("zenoh config access_control: {e}"))
}

/// Opens a session on a prepared configuration.
pub async fn open_config(c: Config) -> Result<zenoh::Session, String> {
    zenoh::open(c)
        .await
        .map_err(|e| format!("cannot open the zenoh session: {e}"))
}

/// Opens a client session of these routers, authenticated when a
/// credential is given (a secured run's world or agent).
pub async fn open_client(
    connect: Vec<String>,
    credential: Option<&Credential>,
) -> Result<zenoh::Session, String> {
    let mut c = config(&BusMode::Client(connect))?;
    if let Some(cred) = credential {
        authenticate(&mut c, cred)?;
    }
    open_config(c).await
}

/// A free TCP port on 127.0.0.1, found by binding port 0.
pub fn free_loopback_port() -> Result<u16, String> {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .map_err(|e| format!("no free loopback port: {e}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_router_config_raises_the_session_limits_and_keeps_multicast_off() {
        let c = config(&BusMode::Router {
            listen: vec!["tcp/127.0.0.1:7447".into()],
            connect: vec!["tcp/127.0.0.1:7448".into()],
        })
        .unwrap();
        let get = |k: &str| c.get_json(k).unwrap();
        assert_eq!(get("transport/unicast/max_sessions"), "10000");
        assert_eq!(get("transport/unicast/accept_pending"), "10000");
        assert_eq!(get("scouting/multicast/enabled"), "false");
        assert_eq!(get("connect/endpoints"), r#"["tcp/127.0.0.1:7448"]"#);
    }
}
