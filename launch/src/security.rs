//! A run's bus security: a credential per process and an access-control
//! list generated from the manifest, default deny (DESIGN.md,
//! "Authentication and access control"; ARCHITECTURE.md, "Who may speak").
//!
//! The launcher draws a user and a password for the world, for each vehicle
//! and for an observer, writes them as zenoh's `user:password` dictionary
//! (`bus/dictionary`, mode 0600) and opens its router with that dictionary
//! and [`acl`]. Each child gets its own credential in its environment
//! ([`USER_ENV`], [`PASSWORD_ENV`]: `/proc/<pid>/environ` is readable by its
//! owner alone), never on its command line. No credential is written to a
//! log, the manifest, the summary or the report: only the dictionary and
//! the observer's own file (`bus/observer`, 0600) hold them.
//!
//! Over several hosts, `etiquette credentials` ([`draw_for_run`]) writes the
//! same files for one run, also with a credential for the shards'
//! launchers and one the routers link to each other with; every host's
//! router and launcher reads them back ([`RunSecurity::load`]).

use std::collections::BTreeMap;
use std::fmt;
use std::io::Write as _;
use std::os::unix::fs::{OpenOptionsExt as _, PermissionsExt as _};
use std::path::{Path, PathBuf};

use etiquette_common::consensus::Policy;
use etiquette_common::keys::{Keys, ROOT};
use etiquette_common::reservation::{junction_count, manager_name};
use etiquette_common::VehicleId;
use serde_json::{json, Value};

/// The environment variable that carries a child's user name.
pub const USER_ENV: &str = "ETIQUETTE_BUS_USER";
/// The environment variable that carries a child's password.
pub const PASSWORD_ENV: &str = "ETIQUETTE_BUS_PASSWORD";
/// The world's user name.
pub const WORLD_USER: &str = "world";
/// The generated observer's user name.
pub const OBSERVER_USER: &str = "observer";
/// A shard's launcher's user name, on a run over several hosts (where the
/// launcher is a client of its host's router).
pub const LAUNCHER_USER: &str = "launcher";
/// The user name every router of a run over several hosts links to the
/// others with.
pub const ROUTER_USER: &str = "router";

/// A user name and its password. `Debug` shows the user only.
#[derive(Clone, PartialEq, Eq)]
pub struct Credential {
    /// The user name (a vehicle's id, `world`, or the observer's).
    pub user: String,
    password: String,
}

impl fmt::Debug for Credential {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Credential")
            .field("user", &self.user)
            .field("password", &"<hidden>")
            .finish()
    }
}

impl Credential {
    /// A credential for `user` with 128 random bits as its password.
    pub fn generate(user: &str) -> Result<Self, String> {
        Self::new(user, random_hex()?)
    }

    /// A credential, checked as zenoh's dictionary reads one: a non-empty
    /// user without `:` and a non-empty password, neither with surrounding
    /// white space nor a line break.
    pub fn new(user: &str, password: String) -> Result<Self, String> {
        let clean = |s: &str| !s.is_empty() && s.trim() == s && !s.contains(['\n', '\r']);
        if !clean(user) || user.contains(':') {
            return Err(format!(
                "user {user:?}: must be non-empty, without ':', line breaks or surrounding spaces"
            ));
        }
        if !clean(&password) {
            return Err(format!(
                "the password of {user}: must be non-empty, without line breaks or surrounding spaces"
            ));
        }
        Ok(Self {
            user: user.to_owned(),
            password,
        })
    }

    /// `USER:PASSWORD` (the password may contain `:`).
    pub fn parse(s: &str) -> Result<Self, String> {
        let (user, password) = s
            .split_once(':')
            .ok_or_else(|| "expected USER:PASSWORD".to_owned())?;
        Self::new(user, password.to_owned())
    }

    /// The password.
    pub fn password(&self) -> &str {
        &self.password
    }

    /// A child's credential from its environment: `None` when neither
    /// variable is set (an open run), an error naming the missing one when
    /// only one is.
    pub fn from_env() -> Result<Option<Self>, String> {
        match (std::env::var(USER_ENV), std::env::var(PASSWORD_ENV)) {
            (Ok(user), Ok(password)) => Self::new(&user, password)
                .map(Some)
                .map_err(|e| format!("{USER_ENV}/{PASSWORD_ENV}: {e}")),
            (Err(_), Err(_)) => Ok(None),
            (Ok(_), Err(_)) => Err(format!("{USER_ENV} is set but {PASSWORD_ENV} is not")),
            (Err(_), Ok(_)) => Err(format!("{PASSWORD_ENV} is set but {USER_ENV} is not")),
        }
    }

    /// The two environment variables that hand this credential to a child.
    pub fn env(&self) -> [(&'static str, &str); 2] {
        [(USER_ENV, &self.user), (PASSWORD_ENV, &self.password)]
    }
}

/// The credentials of one secured run, and where they are written.
#[derive(Debug)]
pub struct RunSecurity {
    /// The world's.
    pub world: Credential,
    /// Each vehicle's, by id.
    pub vehicles: BTreeMap<VehicleId, Credential>,
    /// Each junction's reservation manager's (`--policy reservation`).
    pub managers: BTreeMap<usize, Credential>,
    /// The observer's (given with `--observer`, or generated).
    pub observer: Credential,
    /// A shard's launcher's, on its host's router.
    pub launcher: Credential,
    /// The routers', on each other's links.
    pub router: Credential,
    /// The routers' zenoh ids, one per host (`etiquette router --host I`):
    /// a router that links to another knows the link by that router's id
    /// (zenoh's usrpwd authenticates only the side that opens a link).
    /// Empty on one host.
    pub router_ids: Vec<String>,
    /// Whether the observer's credential was generated (then it is printed
    /// once) or given.
    pub observer_generated: bool,
    /// The router's dictionary, `bus/dictionary` (0600).
    pub dictionary: PathBuf,
    /// The observer's credential alone, `bus/observer` (0600).
    pub observer_file: PathBuf,
    /// The access-control list as the router got it, `bus/acl.json` (no
    /// secrets in it).
    pub acl: Value,
}

impl RunSecurity {
    /// Draws a credential per process of the run (the world, each vehicle
    /// of `ids`, the observer unless given, a shard's launcher, the
    /// routers) and writes them into `dir` (a run's `bus/`, or what
    /// `etiquette credentials` writes for every host of a run).
    pub fn create(
        dir: &Path,
        keys: &Keys,
        ids: &[VehicleId],
        observer: Option<Credential>,
        hosts: usize,
        policy: Policy,
        managers: usize,
    ) -> Result<Self, String> {
        let taken = |u: &str| {
            [WORLD_USER, LAUNCHER_USER, ROUTER_USER].contains(&u)
                || u.starts_with("manager-")
                || ids.iter().any(|id| id.as_str() == u)
        };
        let (observer, observer_generated) = match observer {
            Some(o) if taken(&o.user) => {
                return Err(format!(
                    "--observer: user {} is one of the run's own (the world's, a vehicle's, the launcher's or the routers'); choose another name",
                    o.user
                ))
            }
            Some(o) => (o, false),
            None => (Credential::generate(OBSERVER_USER)?, true),
        };
        let world = Credential::generate(WORLD_USER)?;
        let launcher = Credential::generate(LAUNCHER_USER)?;
        let router = Credential::generate(ROUTER_USER)?;
        let router_ids = (0..hosts)
            .map(|_| random_hex())
            .collect::<Result<Vec<_>, String>>()?;
        let vehicles = ids
            .iter()
            .map(|id| Ok((id.clone(), Credential::generate(id.as_str())?)))
            .collect::<Result<BTreeMap<_, _>, String>>()?;
        let managers = (0..managers)
            .map(|j| Ok((j, Credential::generate(&manager_name(j))?)))
            .collect::<Result<BTreeMap<_, _>, String>>()?;
        std::fs::create_dir_all(dir)
            .and_then(|()| std::fs::set_permissions(dir, std::fs::Permissions::from_mode(0o700)))
            .map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
        let line = |c: &Credential| format!("{}:{}\n", c.user, c.password);
        let mut dictionary = line(&world) + &line(&observer) + &line(&launcher) + &line(&router);
        for c in vehicles.values().chain(managers.values()) {
            dictionary += &line(c);
        }
        let dictionary_path = dir.join("dictionary");
        write_private(&dictionary_path, dictionary.as_bytes())?;
        let observer_file = dir.join("observer");
        write_private(&observer_file, line(&observer).as_bytes())?;
        let acl = acl(
            keys,
            ids,
            &observer.user,
            &router_ids,
            policy,
            managers.len(),
        );
        if !router_ids.is_empty() {
            let path = dir.join("routers");
            std::fs::write(&path, router_ids.join("\n") + "\n")
                .map_err(|e| format!("cannot write {}: {e}", path.display()))?;
        }
        let acl_path = dir.join("acl.json");
        std::fs::write(
            &acl_path,
            serde_json::to_vec_pretty(&acl).map_err(|e| e.to_string())?,
        )
        .map_err(|e| format!("cannot write {}: {e}", acl_path.display()))?;
        Ok(Self {
            world,
            vehicles,
            managers,
            observer,
            observer_generated,
            launcher,
            router,
            router_ids,
            dictionary: dictionary_path,
            observer_file,
            acl,
        })
    }

    /// The credentials `create` wrote into `dir`, read back (on another
    /// host of the run, by its router or its launcher).
    pub fn load(dir: &Path) -> Result<Self, String> {
        let read = |name: &str| {
            let path = dir.join(name);
            std::fs::read_to_string(&path)
                .map_err(|e| format!("cannot read {}: {e}", path.display()))
        };
        let mut users: BTreeMap<String, Credential> = BTreeMap::new();
        for (n, line) in read("dictionary")?.lines().enumerate() {
            let c = Credential::parse(line.trim())
                .map_err(|e| format!("{}/dictionary line {}: {e}", dir.display(), n + 1))?;
            users.insert(c.user.clone(), c);
        }
        let observer = Credential::parse(read("observer")?.trim())
            .map_err(|e| format!("{}/observer: {e}", dir.display()))?;
        let acl: Value = serde_json::from_str(&read("acl.json")?)
            .map_err(|e| format!("{}/acl.json: {e}", dir.display()))?;
        let router_ids = match read("routers") {
            Ok(text) => text
                .lines()
                .map(|l| l.trim().to_owned())
                .filter(|l| !l.is_empty())
                .collect(),
            Err(_) => Vec::new(),
        };
        let mut take = |user: &str| {
            users
                .remove(user)
                .ok_or_else(|| format!("{}/dictionary: no credential for {user}", dir.display()))
        };
        let world = take(WORLD_USER)?;
        let launcher = take(LAUNCHER_USER)?;
        let router = take(ROUTER_USER)?;
        users.remove(&observer.user);
        let managers: BTreeMap<usize, Credential> = users
            .iter()
            .filter_map(|(u, c)| Some((u.strip_prefix("manager-")?.parse().ok()?, c.clone())))
            .collect();
        users.retain(|u, _| !u.starts_with("manager-"));
        let vehicles = users
            .into_iter()
            .map(|(user, c)| (VehicleId::new(user), c))
            .collect();
        Ok(Self {
            world,
            vehicles,
            managers,
            observer,
            observer_generated: false,
            launcher,
            router,
            router_ids,
            dictionary: dir.join("dictionary"),
            observer_file: dir.join("observer"),
            acl,
        })
    }

    /// Whether these credentials were drawn for this run: its key prefix
    /// in the access list, a credential for each of its vehicles.
    pub fn check(&self, keys: &Keys, ids: &[VehicleId], policy: Policy) -> Result<(), String> {
        let prefix = format!("{}/", keys.base());
        let announce = keys.announce_all();
        let lets_announce = self.acl["rules"].as_array().is_some_and(|rules| {
            rules.iter().any(|r| {
                r["key_exprs"]
                    .as_array()
                    .is_some_and(|ks| ks.iter().any(|k| k.as_str() == Some(announce.as_str())))
            })
        });
        let ready = keys.ready_all();
        let lets_reserve = self.acl["rules"].as_array().is_some_and(|rules| {
            rules.iter().any(|r| {
                r["key_exprs"]
                    .as_array()
                    .is_some_and(|ks| ks.iter().any(|k| k.as_str() == Some(ready.as_str())))
            })
        });
        if lets_announce != (policy == Policy::Announce)
            || lets_reserve != (policy == Policy::Reservation)
        {
            return Err(format!(
                "{}: drawn for another policy (this run's is {}; draw them with --policy {})",
                self.dictionary.display(),
                policy.name(),
                policy.name()
            ));
        }
        let for_run = self.acl["rules"].as_array().is_some_and(|rules| {
            rules.iter().any(|r| {
                r["key_exprs"].as_array().is_some_and(|ks| {
                    ks.iter()
                        .any(|k| k.as_str().is_some_and(|k| k.starts_with(&prefix)))
                })
            })
        });
        if !for_run {
            return Err(format!(
                "{}: drawn for another run (its access list is not for {})",
                self.dictionary.display(),
                keys.base()
            ));
        }
        match ids.iter().find(|id| !self.vehicles.contains_key(*id)) {
            Some(id) => Err(format!(
                "{}: no credential for {id}: drawn for another scenario or seed",
                self.dictionary.display()
            )),
            None => Ok(()),
        }
    }

    /// Junction `j`'s manager's credential.
    pub fn manager(&self, j: usize) -> Result<&Credential, String> {
        self.managers
            .get(&j)
            .ok_or_else(|| format!("no credential for the manager of junction {j}"))
    }

    /// A vehicle's credential.
    pub fn vehicle(&self, id: &VehicleId) -> Result<&Credential, String> {
        self.vehicles
            .get(id)
            .ok_or_else(|| format!("no credential for {id}: not a vehicle of this run"))
    }
}

/// `etiquette credentials`: draws the credentials of the run `run_id` of
/// `scenario` (its demand, from the seed) into `out`; the number of users.
pub fn draw_for_run(
    scenario: &Path,
    seed: Option<u64>,
    run_id: &str,
    out: &Path,
    observer: Option<Credential>,
    hosts: usize,
    policy: Policy,
) -> Result<usize, String> {
    if hosts == 0 {
        return Err("--hosts 0: a run spans at least one host".into());
    }
    if !etiquette_common::keys::valid_run_prefix(run_id) {
        return Err(format!(
            "--run-id {run_id:?}: not a key chunk (no '/', '*', '$', '#', '?', and not empty)"
        ));
    }
    let s = etiquette_common::scenario::Scenario::load(scenario).map_err(|e| e.to_string())?;
    let demand = s.draw_demand(seed.unwrap_or(s.seed));
    let ids: Vec<VehicleId> = demand.iter().map(|a| a.id.clone()).collect();
    let managers = match policy {
        Policy::Reservation => {
            let road = etiquette_common::run::RunRoad::new(&s).map_err(|e| format!("road: {e}"))?;
            junction_count(&road)
        }
        _ => 0,
    };
    let sec = RunSecurity::create(
        out,
        &Keys::new(run_id),
        &ids,
        observer,
        hosts,
        policy,
        managers,
    )?;
    Ok(sec.vehicles.len() + sec.managers.len() + 5)
}

/// 128 random bits from the system, in hex (a password, a zenoh id).
fn random_hex() -> Result<String, String> {
    let mut bytes = [0u8; 16];
    getrandom::fill(&mut bytes)
        .map_err(|e| format!("cannot draw random bits from the system: {e}"))?;
    // a zenoh id may not start with a 0 digit ("leading 0s are not
    // valid"): the first byte's high nibble is its first digit
    bytes[0] |= 0x10;
    Ok(bytes.iter().map(|b| format!("{b:02x}")).collect())
}

/// Writes a file only its owner can read, whether or not it existed.
fn write_private(path: &Path, bytes: &[u8]) -> Result<(), String> {
    let err = |e: std::io::Error| format!("cannot write {}: {e}", path.display());
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .create(true)
        .truncate(true)
        .mode(0o600)
        .open(path)
        .map_err(err)?;
    // an existing file keeps its mode on open: narrow it before writing
    f.set_permissions(std::fs::Permissions::from_mode(0o600))
        .map_err(err)?;
    f.write_all(bytes).map_err(err)
}

/// The router's access-control list for a run (zenoh's `access_control`),
/// default deny. Flows are the router's: *ingress* is what it takes from a
/// client, *egress* what it sends to one; receiving a key takes an ingress
/// `declare_subscriber` and an egress `put`.
///
/// - vehicle `i`: ingress `put` on its beacons `cell/*/*/*/*/i` and `cmd/i`;
///   ingress `liveliness_token` on `alive/i`; it hears every beacon, the
///   clock and `odom/i`.
/// - the world: ingress `put` on the clock, `odom/*` and `cell/**` (it
///   beacons for lost vehicles); it hears `cmd/*` and the `alive/*` tokens.
/// - the observer: hears everything under `etiquette/v1` (the router
///   carries one run), data and tokens; puts nothing.
///
/// Nobody may put a `delete`, query or declare a queryable. The launcher's
/// own session is the router's, no subject of the list.
pub fn acl(
    keys: &Keys,
    ids: &[VehicleId],
    observer: &str,
    router_ids: &[String],
    policy: Policy,
    managers: usize,
) -> Value {
    let k = |suffix: &str| format!("{}/{suffix}", keys.base());
    // only a control policy's vehicles may say their decisions: under the
    // default ones the router itself keeps every decision off the wire
    let announce = policy == Policy::Announce;
    let rule = |id: String, messages: &[&str], flow: &str, key_exprs: Vec<String>| {
        json!({
            "id": id,
            "messages": messages,
            "flows": [flow],
            "permission": "allow",
            "key_exprs": key_exprs,
        })
    };
    let mut hears = vec![k("cell/**"), k("clock")];
    if announce {
        hears.push(keys.announce_all());
    }
    // the observer's: the whole root, not only the run's prefix, so that a
    // tool may subscribe to `etiquette/v1/**` (a subscription is judged by
    // its own key expression, which a rule must include); the router
    // carries this one run
    let everything = format!("{ROOT}/**");
    let mut rules = vec![
        rule(
            "vehicles-subscribe".into(),
            &["declare_subscriber"],
            "ingress",
            hears.clone(),
        ),
        rule("vehicles-receive".into(), &["put"], "egress", hears),
        rule(
            "world-put".into(),
            &["put"],
            "ingress",
            vec![k("clock"), k("odom/*"), k("cell/**")],
        ),
        rule(
            "world-subscribe".into(),
            &["declare_subscriber"],
            "ingress",
            vec![k("cmd/*")],
        ),
        rule("world-receive".into(), &["put"], "egress", vec![k("cmd/*")]),
        rule(
            "world-watch".into(),
            &["declare_liveliness_subscriber"],
            "ingress",
            vec![k("alive/*")],
        ),
        rule(
            "world-see-tokens".into(),
            &["liveliness_token"],
            "egress",
            vec![k("alive/*")],
        ),
        rule(
            "observer-subscribe".into(),
            &["declare_subscriber", "declare_liveliness_subscriber"],
            "ingress",
            vec![everything.clone()],
        ),
        rule(
            "observer-receive".into(),
            &["put", "liveliness_token"],
            "egress",
            vec![everything.clone()],
        ),
    ];
    // a shard's launcher (a client of its host's router): the clock and
    // the insertions it spawns by, and the shards' words and records
    let shards = vec![k("over"), k("record/*/*"), k("part/*")];
    let mut launcher_hears = vec![k("clock"), k("odom/*")];
    launcher_hears.extend(shards.iter().cloned());
    rules.push(rule(
        "launcher-put".into(),
        &["put"],
        "ingress",
        shards.clone(),
    ));
    rules.push(rule(
        "launcher-subscribe".into(),
        &["declare_subscriber"],
        "ingress",
        launcher_hears.clone(),
    ));
    rules.push(rule(
        "launcher-receive".into(),
        &["put"],
        "egress",
        launcher_hears,
    ));
    // the routers of the other hosts carry everything, both ways
    let all_messages = [
        "put",
        "delete",
        "declare_subscriber",
        "query",
        "declare_queryable",
        "reply",
        "liveliness_token",
        "declare_liveliness_subscriber",
        "liveliness_query",
    ];
    for flow in ["ingress", "egress"] {
        rules.push(rule(
            format!("routers-{flow}"),
            &all_messages,
            flow,
            vec![everything.clone()],
        ));
    }
    let mut subjects = vec![
        json!({"id": "vehicles", "usernames": ids.iter().map(VehicleId::as_str).collect::<Vec<_>>()}),
        json!({"id": "world", "usernames": [WORLD_USER]}),
        json!({"id": "observer", "usernames": [observer]}),
        json!({"id": "launcher", "usernames": [LAUNCHER_USER]}),
        json!({"id": "routers", "usernames": [ROUTER_USER]}),
    ];
    let mut router_subjects = vec!["routers"];
    if !router_ids.is_empty() {
        // the links a router opens to the others: known by their ids
        subjects.push(json!({"id": "routers-by-id", "zids": router_ids}));
        router_subjects.push("routers-by-id");
    }
    let mut world_rules = vec![
        "world-put",
        "world-subscribe",
        "world-receive",
        "world-watch",
        "world-see-tokens",
    ];
    let reservation = policy == Policy::Reservation;
    if reservation {
        // the managers' words and tokens, which the clock waits for
        rules.push(rule(
            "world-hear-managers".into(),
            &["declare_subscriber"],
            "ingress",
            vec![keys.ready_all()],
        ));
        rules.push(rule(
            "world-managers-words".into(),
            &["put"],
            "egress",
            vec![keys.ready_all()],
        ));
        rules.push(rule(
            "world-watch-managers".into(),
            &["declare_liveliness_subscriber"],
            "ingress",
            vec![keys.manager_alive_all()],
        ));
        rules.push(rule(
            "world-see-managers".into(),
            &["liveliness_token"],
            "egress",
            vec![keys.manager_alive_all()],
        ));
        world_rules.extend([
            "world-hear-managers",
            "world-managers-words",
            "world-watch-managers",
            "world-see-managers",
        ]);
    }
    let mut policies = vec![
        json!({"rules": ["vehicles-subscribe", "vehicles-receive"], "subjects": ["vehicles"]}),
        json!({"rules": world_rules, "subjects": ["world"]}),
        json!({"rules": ["observer-subscribe", "observer-receive"], "subjects": ["observer"]}),
        json!({
            "rules": ["launcher-put", "launcher-subscribe", "launcher-receive"],
            "subjects": ["launcher"],
        }),
        json!({"rules": ["routers-ingress", "routers-egress"], "subjects": router_subjects}),
    ];
    for id in ids {
        let own = |what: &str| format!("{id}-{what}");
        let mut puts = vec![keys.beacon_any_cell(id), keys.cmd(id)];
        if announce {
            puts.push(keys.announce_any_point(id));
        }
        if reservation {
            puts.push(keys.request_any(id));
        }
        let mut own_hears = vec![keys.odom(id)];
        if reservation {
            own_hears.push(keys.replies_for(id));
        }
        rules.push(rule(own("put"), &["put"], "ingress", puts));
        rules.push(rule(
            own("token"),
            &["liveliness_token"],
            "ingress",
            vec![keys.alive(id)],
        ));
        rules.push(rule(
            own("odom-subscribe"),
            &["declare_subscriber"],
            "ingress",
            own_hears.clone(),
        ));
        rules.push(rule(own("odom-receive"), &["put"], "egress", own_hears));
        let subject = format!("vehicle-{id}");
        subjects.push(json!({"id": subject, "usernames": [id.as_str()]}));
        policies.push(json!({
            "rules": [own("put"), own("token"), own("odom-subscribe"), own("odom-receive")],
            "subjects": [subject],
        }));
    }
    for j in 0..managers {
        let name = manager_name(j);
        let own = |what: &str| format!("{name}-{what}");
        let hears = vec![keys.requests_to(j), keys.clock(), keys.over()];
        rules.push(rule(
            own("put"),
            &["put"],
            "ingress",
            vec![keys.replies_of(j), keys.ready(j)],
        ));
        rules.push(rule(
            own("token"),
            &["liveliness_token"],
            "ingress",
            vec![keys.manager_alive(j)],
        ));
        rules.push(rule(
            own("subscribe"),
            &["declare_subscriber"],
            "ingress",
            hears.clone(),
        ));
        rules.push(rule(own("receive"), &["put"], "egress", hears));
        let subject = format!("subject-{name}");
        subjects.push(json!({"id": subject, "usernames": [name]}));
        policies.push(json!({
            "rules": [own("put"), own("token"), own("subscribe"), own("receive")],
            "subjects": [subject],
        }));
    }
    json!({
        "enabled": true,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_credential_rejects_what_the_dictionary_cannot_hold() {
        assert!(Credential::parse("watcher:s3cr:et").is_ok_and(|c| c.password() == "s3cr:et"));
        for bad in [
            "nopassword",
            ":pw",
            "user:",
            " user:pw",
            "user:pw ",
            "user:p\nw",
        ] {
            assert!(Credential::parse(bad).is_err(), "{bad:?} was accepted");
        }
        // every zenoh id drawn reads as one (1 in 16 began with 0 before)
        for _ in 0..200 {
            let id = random_hex().unwrap();
            assert!(!id.starts_with('0'), "{id}");
            let mut c = zenoh::Config::default();
            c.insert_json5("id", &format!("\"{id}\"")).unwrap();
        }
        let c = Credential::generate("v0001").unwrap();
        assert_eq!(c.password().len(), 32);
        assert_ne!(c, Credential::generate("v0001").unwrap());
        assert!(!format!("{c:?}").contains(c.password()));
    }

    #[test]
    fn the_acl_lets_each_vehicle_put_only_its_own_keys() {
        let keys = Keys::new("r1");
        let ids: Vec<VehicleId> = vec!["v0001".into(), "v0002".into()];
        let acl = acl(
            &keys,
            &ids,
            "observer",
            &["1a2b".to_owned()],
            Policy::Reservation,
            2,
        );
        // zenoh reads it (unknown fields are rejected there)
        let mut c = zenoh::Config::default();
        c.insert_json5("access_control", &acl.to_string()).unwrap();
        let rules = acl["rules"].as_array().unwrap();
        let ingress_puts: Vec<&Value> = rules
            .iter()
            .filter(|r| r["flows"][0] == "ingress" && r["messages"][0] == "put")
            .collect();
        let rule = |id: &str| rules.iter().find(|r| r["id"] == id).unwrap();
        assert_eq!(
            rule("v0002-put")["key_exprs"],
            json!([
                "etiquette/v1/r1/cell/*/*/*/*/v0002",
                "etiquette/v1/r1/cmd/v0002",
                "etiquette/v1/r1/reserve/*/request/v0002"
            ])
        );
        assert_eq!(
            rule("manager-1-put")["key_exprs"],
            json!([
                "etiquette/v1/r1/reserve/1/reply/*",
                "etiquette/v1/r1/reserve/1/ready"
            ])
        );
        // the world's, the launcher's, the routers', one per vehicle and
        // one per manager: nobody else puts
        assert_eq!(ingress_puts.len(), 7);
        // a run of the default policy lets no vehicle say a decision
        let quiet = super::acl(&keys, &ids, "observer", &[], Policy::LeastAction, 0);
        let text = quiet.to_string();
        assert!(
            !text.contains("reserve") && !text.contains("announce"),
            "{text}"
        );
        assert_eq!(acl["default_permission"], "deny");
    }
}
