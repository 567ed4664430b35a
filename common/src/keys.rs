//! Key expressions: built here and nowhere else.
//!
//! Everything of a run lives under `<root>/<run>/`, where the root is
//! versioned (`etiquette/v1`) and the run prefix is unique per run, so that
//! parallel runs and tests never hear each other.
//!
//! | key | from → to | body |
//! | --- | --- | --- |
//! | `<root>/<run>/clock` | world → all | [`crate::wire::Tick`] |
//! | `<root>/<run>/odom/<id>` | world → agent `id` | [`crate::wire::Odometry`] |
//! | `<root>/<run>/cmd/<id>` | agent → world | [`crate::wire::Command`] |
//! | `<root>/<run>/cell/<bx>/<by>/<cx>/<cy>/<id>` | agent → agents watching the cell's block | [`crate::wire::Beacon`] |
//! | liveliness `<root>/<run>/alive/<id>` | agent | up / gone |
//! | `<root>/<run>/announce/<point>/<id>` | agent → agents with `point` on their route; only under `--policy announce` | [`crate::wire::Announce`] |
//! | `<root>/<run>/reserve/<j>/request/<id>` | agent → junction `j`'s manager; only under `--policy reservation` | [`crate::wire::Request`], [`crate::wire::Done`] |
//! | `<root>/<run>/reserve/<j>/reply/<id>` | manager `j` → agent `id` | [`crate::wire::Reply`] |
//! | `<root>/<run>/reserve/<j>/ready` | manager `j` → world: tick handled | [`crate::wire::Tick`] |
//! | liveliness `<root>/<run>/reserve/<j>/alive` | manager `j` | up / gone |
//! | `<root>/<run>/record/<shard>/<file>` | launcher of shard `shard` → shard 0's | one file of its agents' record, as written |
//! | `<root>/<run>/part/<shard>` | launcher of shard `shard` → shard 0's | `{"files": n}`: its record is complete |
//! | `<root>/<run>/over` | launcher of shard 0 → the other shards' | empty: the world has ended |
//!
//! A beacon's key names its cell `(cx, cy)` and the cell's **block**
//! `(bx, by)`, the square of [`BLOCK_CELLS`] × [`BLOCK_CELLS`] cells that
//! holds it ([`block_of`]). An agent subscribes per block
//! (`cell/<bx>/<by>/*/*/*`, [`Keys::block`]) and takes only the cells it watches from what it
//! hears: zenoh matches every sample a session receives against every
//! subscriber of that session, one by one, so a few block subscribers cost
//! far less than a hundred cell subscribers, for a few more beacons heard.

use crate::VehicleId;

/// The versioned root of every key.
pub const ROOT: &str = "etiquette/v1";

/// The key family a key belongs to, for auditing a run's traffic.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Family {
    /// `clock`
    Clock,
    /// `odom/<id>`
    Odometry(String),
    /// `cmd/<id>`
    Command(String),
    /// `cell/<bx>/<by>/<cx>/<cy>/<id>`, with the block that holds the cell
    /// (a key whose block does not is not a beacon key)
    Cell(i64, i64, String),
    /// `alive/<id>`
    Alive(String),
    /// `record/<shard>/<file>`
    Record(usize, String),
    /// `part/<shard>`
    Part(usize),
    /// `over`
    Over,
    /// `announce/<point>/<id>`
    Announce(usize, String),
    /// `reserve/<j>/request/<id>`
    Request(usize, String),
    /// `reserve/<j>/reply/<id>`
    Reply(usize, String),
    /// `reserve/<j>/ready`
    Ready(usize),
    /// `reserve/<j>/alive`
    ManagerAlive(usize),
}

impl Family {
    /// The family's name, for counting a run's traffic by family.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Clock => "clock",
            Self::Odometry(_) => "odom",
            Self::Command(_) => "cmd",
            Self::Cell(..) => "cell",
            Self::Alive(_) => "alive",
            Self::Record(..) => "record",
            Self::Part(_) => "part",
            Self::Over => "over",
            Self::Announce(..) => "announce",
            Self::Request(..) => "request",
            Self::Reply(..) => "reply",
            Self::Ready(_) => "ready",
            Self::ManagerAlive(_) => "manager_alive",
        }
    }
}

/// The keys of one run.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Keys {
    base: String,
}

impl Keys {
    /// Keys under `<ROOT>/<run>`. `run` must be a valid key chunk
    /// (no `/`, `*`, `$`, `#`, `?`), checked by [`valid_run_prefix`].
    pub fn new(run: &str) -> Self {
        Self {
            base: format!("{ROOT}/{run}"),
        }
    }

    /// `<root>/<run>`.
    pub fn base(&self) -> &str {
        &self.base
    }

    /// Everything of the run: `<root>/<run>/**`.
    pub fn all(&self) -> String {
        format!("{}/**", self.base)
    }

    /// The world's clock.
    pub fn clock(&self) -> String {
        format!("{}/clock", self.base)
    }

    /// Odometry for one vehicle.
    pub fn odom(&self, id: &VehicleId) -> String {
        format!("{}/odom/{id}", self.base)
    }

    /// Every vehicle's odometry (the launcher hears from it which vehicles
    /// the world has inserted).
    pub fn odom_all(&self) -> String {
        format!("{}/odom/*", self.base)
    }

    /// One vehicle's commands.
    pub fn cmd(&self, id: &VehicleId) -> String {
        format!("{}/cmd/{id}", self.base)
    }

    /// Every vehicle's commands (the world subscribes to this).
    pub fn cmd_all(&self) -> String {
        format!("{}/cmd/*", self.base)
    }

    /// A vehicle's beacon in cell `(cx, cy)`, under the cell's block.
    pub fn beacon(&self, cx: i64, cy: i64, id: &VehicleId) -> String {
        let (bx, by) = block_of((cx, cy));
        format!("{}/cell/{bx}/{by}/{cx}/{cy}/{id}", self.base)
    }

    /// A vehicle's beacons in any cell (what an access-control list lets
    /// it put).
    pub fn beacon_any_cell(&self, id: &VehicleId) -> String {
        format!("{}/cell/*/*/*/*/{id}", self.base)
    }

    /// Every beacon in cell `(cx, cy)`.
    pub fn cell(&self, cx: i64, cy: i64) -> String {
        let (bx, by) = block_of((cx, cy));
        format!("{}/cell/{bx}/{by}/{cx}/{cy}/*", self.base)
    }

    /// Every beacon in block `(bx, by)` (what an agent subscribes to).
    pub fn block(&self, bx: i64, by: i64) -> String {
        format!("{}/cell/{bx}/{by}/*/*/*", self.base)
    }

    /// A vehicle's announced order at a conflict point (`--policy
    /// announce` only).
    pub fn announce(&self, point: usize, id: &VehicleId) -> String {
        format!("{}/announce/{point}/{id}", self.base)
    }

    /// Every announcement at a conflict point.
    pub fn announce_at(&self, point: usize) -> String {
        format!("{}/announce/{point}/*", self.base)
    }

    /// A vehicle's announcements at any point (what an access-control
    /// list lets it put).
    pub fn announce_any_point(&self, id: &VehicleId) -> String {
        format!("{}/announce/*/{id}", self.base)
    }

    /// Every announcement of the run (what an access-control list lets a
    /// vehicle hear).
    pub fn announce_all(&self) -> String {
        format!("{}/announce/**", self.base)
    }

    /// A vehicle's requests to junction `j`'s manager, and its Done words.
    pub fn request(&self, j: usize, id: &VehicleId) -> String {
        format!("{}/reserve/{j}/request/{id}", self.base)
    }

    /// Every request to junction `j`'s manager.
    pub fn requests_to(&self, j: usize) -> String {
        format!("{}/reserve/{j}/request/*", self.base)
    }

    /// A vehicle's requests to any manager (what an access list lets it put).
    pub fn request_any(&self, id: &VehicleId) -> String {
        format!("{}/reserve/*/request/{id}", self.base)
    }

    /// Manager `j`'s reply to a vehicle.
    pub fn reply(&self, j: usize, id: &VehicleId) -> String {
        format!("{}/reserve/{j}/reply/{id}", self.base)
    }

    /// Every manager's replies to a vehicle.
    pub fn replies_for(&self, id: &VehicleId) -> String {
        format!("{}/reserve/*/reply/{id}", self.base)
    }

    /// Every reply of manager `j` (what an access list lets it put).
    pub fn replies_of(&self, j: usize) -> String {
        format!("{}/reserve/{j}/reply/*", self.base)
    }

    /// Manager `j`'s word that it has handled a tick.
    pub fn ready(&self, j: usize) -> String {
        format!("{}/reserve/{j}/ready", self.base)
    }

    /// Every manager's word.
    pub fn ready_all(&self) -> String {
        format!("{}/reserve/*/ready", self.base)
    }

    /// Manager `j`'s liveliness token.
    pub fn manager_alive(&self, j: usize) -> String {
        format!("{}/reserve/{j}/alive", self.base)
    }

    /// Every manager's liveliness token.
    pub fn manager_alive_all(&self) -> String {
        format!("{}/reserve/*/alive", self.base)
    }

    /// A vehicle's liveliness token.
    pub fn alive(&self, id: &VehicleId) -> String {
        format!("{}/alive/{id}", self.base)
    }

    /// Every liveliness token of the run.
    pub fn alive_all(&self) -> String {
        format!("{}/alive/*", self.base)
    }

    /// One file of a shard's record (`--shard`): `file` is a file name of
    /// its `agents/` directory, a valid key chunk.
    pub fn record(&self, shard: usize, file: &str) -> String {
        format!("{}/record/{shard}/{file}", self.base)
    }

    /// Every shard's record files.
    pub fn record_all(&self) -> String {
        format!("{}/record/*/*", self.base)
    }

    /// A shard's word that its record is complete.
    pub fn part(&self, shard: usize) -> String {
        format!("{}/part/{shard}", self.base)
    }

    /// Every shard's word.
    pub fn part_all(&self) -> String {
        format!("{}/part/*", self.base)
    }

    /// Shard 0's word that the world has ended.
    pub fn over(&self) -> String {
        format!("{}/over", self.base)
    }

    /// Classifies a key of this run; `None` for anything outside the table.
    pub fn family(&self, key: &str) -> Option<Family> {
        let rest = key.strip_prefix(&self.base)?.strip_prefix('/')?;
        let parts: Vec<&str> = rest.split('/').collect();
        let id_ok = |s: &str| !s.is_empty();
        match parts.as_slice() {
            ["clock"] => Some(Family::Clock),
            ["over"] => Some(Family::Over),
            ["odom", id] if id_ok(id) => Some(Family::Odometry((*id).to_owned())),
            ["cmd", id] if id_ok(id) => Some(Family::Command((*id).to_owned())),
            ["alive", id] if id_ok(id) => Some(Family::Alive((*id).to_owned())),
            ["record", shard, file] if id_ok(file) => {
                Some(Family::Record(shard.parse().ok()?, (*file).to_owned()))
            }
            ["part", shard] => Some(Family::Part(shard.parse().ok()?)),
            ["announce", point, id] if id_ok(id) => {
                Some(Family::Announce(point.parse().ok()?, (*id).to_owned()))
            }
            ["reserve", j, "request", id] if id_ok(id) => {
                Some(Family::Request(j.parse().ok()?, (*id).to_owned()))
            }
            ["reserve", j, "reply", id] if id_ok(id) => {
                Some(Family::Reply(j.parse().ok()?, (*id).to_owned()))
            }
            ["reserve", j, "ready"] => Some(Family::Ready(j.parse().ok()?)),
            ["reserve", j, "alive"] => Some(Family::ManagerAlive(j.parse().ok()?)),
            ["cell", bx, by, cx, cy, id] if id_ok(id) => {
                let cell: (i64, i64) = (cx.parse().ok()?, cy.parse().ok()?);
                let block: (i64, i64) = (bx.parse().ok()?, by.parse().ok()?);
                (block_of(cell) == block).then(|| Family::Cell(cell.0, cell.1, (*id).to_owned()))
            }
            _ => None,
        }
    }

    /// The id in an `alive/<id>` or `cmd/<id>` key.
    pub fn last_chunk(key: &str) -> &str {
        key.rsplit('/').next().unwrap_or("")
    }
}

/// Whether `run` may be used as a run prefix (one key chunk).
pub fn valid_run_prefix(run: &str) -> bool {
    !run.is_empty()
        && run.len() <= 128
        && run
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_' || c == '.')
}

/// The side of a block of cells, in cells: 4 × 4 cells of 20 m make a
/// block of 80 m, about the disc an agent watches about a conflict point
/// (`horizon_m` 60 m and a cell of margin), so such a disc touches 4 to 9
/// blocks where it touches about 50 cells.
pub const BLOCK_CELLS: i64 = 4;

/// The block `(bx, by)` that holds cell `(cx, cy)`.
pub fn block_of((cx, cy): (i64, i64)) -> (i64, i64) {
    (cx.div_euclid(BLOCK_CELLS), cy.div_euclid(BLOCK_CELLS))
}

/// The cell `(cx, cy)` containing the point `(x, y)` for cells of `cell_m`.
pub fn cell_of(x: f64, y: f64, cell_m: f64) -> (i64, i64) {
    ((x / cell_m).floor() as i64, (y / cell_m).floor() as i64)
}

/// Every cell that intersects the disc of `radius_m` about `(x, y)`, plus a
/// margin of one cell (DESIGN.md: subscribe before a cell matters), sorted.
pub fn cells_within(x: f64, y: f64, radius_m: f64, cell_m: f64) -> Vec<(i64, i64)> {
    let (cx, cy) = cell_of(x, y, cell_m);
    let r = (radius_m / cell_m).ceil() as i64 + 1;
    let mut out = Vec::new();
    for i in cx - r..=cx + r {
        for j in cy - r..=cy + r {
            // distance from the point to the cell's square
            let (x0, y0) = (i as f64 * cell_m, j as f64 * cell_m);
            let dx = (x0 - x).max(0.0).max(x - (x0 + cell_m));
            let dy = (y0 - y).max(0.0).max(y - (y0 + cell_m));
            if (dx * dx + dy * dy).sqrt() <= radius_m + cell_m {
                out.push((i, j));
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_classify_back() {
        let k = Keys::new("t1");
        let id = VehicleId::new("v0001");
        assert_eq!(k.family(&k.clock()), Some(Family::Clock));
        assert_eq!(
            k.family(&k.odom(&id)),
            Some(Family::Odometry("v0001".into()))
        );
        assert_eq!(k.family(&k.cmd(&id)), Some(Family::Command("v0001".into())));
        assert_eq!(
            k.family(&k.beacon(-1, 2, &id)),
            Some(Family::Cell(-1, 2, "v0001".into()))
        );
        assert_eq!(k.beacon(-1, 2, &id), "etiquette/v1/t1/cell/-1/0/-1/2/v0001");
        assert_eq!(
            k.family("etiquette/v1/t1/cell/0/0/-1/2/v0001"),
            None,
            "a cell outside the key's block"
        );
        assert_eq!(k.family("etiquette/v1/t1/cell/-1/2/v0001"), None);
        assert_eq!(k.family(&k.alive(&id)), Some(Family::Alive("v0001".into())));
        assert_eq!(
            k.family(&k.record(2, "v0001.jsonl")),
            Some(Family::Record(2, "v0001.jsonl".into()))
        );
        assert_eq!(k.family(&k.part(1)), Some(Family::Part(1)));
        assert_eq!(k.family(&k.over()), Some(Family::Over));
        assert_eq!(
            k.family(&k.announce(4, &id)),
            Some(Family::Announce(4, "v0001".into()))
        );
        assert_eq!(k.family("etiquette/v1/t1/announce/x/v0001"), None);
        assert_eq!(
            k.family(&k.request(2, &id)),
            Some(Family::Request(2, "v0001".into()))
        );
        assert_eq!(
            k.family(&k.reply(2, &id)),
            Some(Family::Reply(2, "v0001".into()))
        );
        assert_eq!(k.family(&k.ready(3)), Some(Family::Ready(3)));
        assert_eq!(k.family(&k.manager_alive(3)), Some(Family::ManagerAlive(3)));
        assert_eq!(k.family("etiquette/v1/t1/order/v0001"), None);
        assert_eq!(k.family("etiquette/v1/t2/clock"), None);
        assert!(
            valid_run_prefix("cross-smoke-7_a1")
                && !valid_run_prefix("a/b")
                && !valid_run_prefix("*")
        );
    }

    #[test]
    fn cells_cover_the_disc() {
        let cells = cells_within(5.0, 5.0, 12.0, 10.0);
        assert!(cells.contains(&(0, 0)) && cells.contains(&(1, 1)) && cells.contains(&(-1, -1)));
        assert!(cells.contains(&(2, 0)), "margin of one cell");
        assert!(!cells.contains(&(5, 5)));
        assert_eq!(cell_of(-0.1, 0.0, 10.0), (-1, 0));
    }

    #[test]
    fn blocks_tile_the_plane() {
        let b = BLOCK_CELLS;
        assert_eq!(block_of((0, 0)), (0, 0));
        assert_eq!(block_of((b - 1, b - 1)), (0, 0));
        assert_eq!(block_of((b, -1)), (1, -1));
        assert_eq!(block_of((-b, -b - 1)), (-1, -2));
    }
}
