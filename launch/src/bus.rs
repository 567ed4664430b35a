//! One place where bus arguments become a `zenoh::Config`.

use zenoh::Config;

/// How a process reaches the bus.
#[derive(Debug, Clone)]
pub enum BusMode {
    /// The launcher's embedded router, listening on these endpoints.
    Router(Vec<String>),
    /// A client of these routers.
    Client(Vec<String>),
}

/// A zenoh configuration: multicast scouting off, loopback only unless the
/// user names other endpoints, and no listening at all for clients.
pub fn config(mode: &BusMode) -> Result<Config, String> {
    let mut c = Config::default();
    let set = |c: &mut Config, key: &str, value: String| {
        c.insert_json5(key, &value)
            .map_err(|e| format!("zenoh config {key} = {value}: {e}"))
    };
    set(&mut c, "scouting/multicast/enabled", "false".into())?;
    set(&mut c, "scouting/gossip/enabled", "false".into())?;
    match mode {
        BusMode::Router(listen) => {
            set(&mut c, "mode", "\"router\"".into())?;
            set(
                &mut c,
                "listen/endpoints",
                serde_json::to_string(listen).map_err(|e| e.to_string())?,
            )?;
            set(&mut c, "connect/endpoints", "[]".into())?;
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

/// Opens a session.
pub async fn open(mode: &BusMode) -> Result<zenoh::Session, String> {
    zenoh::open(config(mode)?)
        .await
        .map_err(|e| format!("cannot open the zenoh session: {e}"))
}

/// A free TCP port on 127.0.0.1, found by binding port 0.
pub fn free_loopback_port() -> Result<u16, String> {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .map_err(|e| format!("no free loopback port: {e}"))
}
