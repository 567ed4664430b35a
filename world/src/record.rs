//! The run record's files: trajectories and events.

use std::fs::File;
use std::io::{BufWriter, Write};

use serde_json::json;

use crate::round6;

pub(crate) struct Record {
    pub(crate) traj: BufWriter<File>,
    pub(crate) events: BufWriter<File>,
    pub(crate) dt: f64,
}

impl Record {
    pub(crate) fn event(
        &mut self,
        k: u64,
        t: f64,
        event: &str,
        fields: serde_json::Value,
    ) -> std::io::Result<()> {
        let mut obj = json!({"k": k, "t": round6(t), "event": event});
        if let (Some(o), Some(f)) = (obj.as_object_mut(), fields.as_object()) {
            for (key, v) in f {
                o.insert(key.clone(), v.clone());
            }
        }
        writeln!(self.events, "{obj}")
    }
}
