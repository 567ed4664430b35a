//! `events.jsonl` read line by line, without building what nobody reads.
//!
//! A faulty run writes one `fault` record per message it delayed, dropped
//! or duplicated: `b3d/jnc02` at drop 0.3 and delay 5 has 444 000 of them
//! (56 MB) beside a few hundred events the summary and the report use.
//! Built as `serde_json::Value`s they took about 500 MB per reading, and
//! an `etiquette sweep` kept the peak of every worker (13 GB over a
//! 96-run sweep). So each line is first read only for its `event` and
//! `k` ([`Head`]); per-message fault records are checked to be JSON and
//! skipped ([`kept_lines`]), and the others are built in full.

use std::borrow::Cow;
use std::path::Path;

use serde::Deserialize;
use serde_json::Value;

/// What a line is, and when: the rest of it is checked, not kept.
#[derive(Debug, Deserialize)]
pub(crate) struct Head<'a> {
    /// The event's kind.
    #[serde(borrow, default)]
    pub event: Option<Cow<'a, str>>,
    /// Its tick, as written (read as a tick by [`Head::tick`]).
    #[serde(default)]
    k: Option<serde_json::Number>,
    /// Whose receive path it is a record of: only the per-message fault
    /// records have one (not, say, the launcher's crash records).
    #[serde(default)]
    receiver: Option<serde::de::IgnoredAny>,
}

impl<'a> Head<'a> {
    /// Reads `line`'s head; an error if the line is not one JSON object.
    pub fn of(line: &'a str) -> Result<Self, serde_json::Error> {
        serde_json::from_str(line)
    }

    /// A per-message fault record (`"event": "fault"` with a `receiver`):
    /// one per message dropped, delayed or duplicated.
    pub fn is_fault(&self) -> bool {
        self.event.as_deref() == Some("fault") && self.receiver.is_some()
    }

    /// Any fault record (`"event": "fault"`): a message's, or an injected
    /// crash's; what `faults_injected` counts.
    pub fn is_any_fault(&self) -> bool {
        self.event.as_deref() == Some("fault")
    }

    /// Its tick, when it has one that is a tick.
    pub fn tick(&self) -> Option<u64> {
        self.k.as_ref().and_then(serde_json::Number::as_u64)
    }
}

/// The non-blank lines of the `events.jsonl` text `text`, numbered from 1,
/// but its per-message fault records unless `with_faults`; a line whose
/// head is not JSON is an error with its number.
pub(crate) fn kept_lines(
    text: &str,
    with_faults: bool,
) -> impl Iterator<Item = Result<(usize, &str), (usize, serde_json::Error)>> {
    text.lines()
        .enumerate()
        .filter(|(_, line)| !line.trim().is_empty())
        .filter_map(move |(i, line)| match Head::of(line) {
            Ok(head) if !with_faults && head.is_fault() => None,
            Ok(_) => Some(Ok((i + 1, line))),
            Err(e) => Some(Err((i + 1, e))),
        })
}

/// Every event of `path` but its per-message fault records, in file order.
/// A line that is not JSON is an error naming the file and the line.
pub(crate) fn read_events(path: &Path) -> Result<Vec<Value>, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let bad = |(n, e): (usize, serde_json::Error)| format!("{} line {n}: {e}", path.display());
    kept_lines(&text, false)
        .map(|kept| {
            let (n, line) = kept.map_err(bad)?;
            serde_json::from_str(line).map_err(|e| bad((n, e)))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fault_records_are_skipped_and_the_rest_is_kept_in_order() {
        let dir = std::env::temp_dir().join(format!("etq-lines-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("events.jsonl");
        std::fs::write(
            &path,
            concat!(
                "{\"event\":\"spawn\",\"k\":1,\"id\":\"a\"}\n",
                "{\"event\":\"fault\",\"fault\":\"delay\",\"k\":2,\"delay\":5,\"receiver\":\"b\"}\n",
                "\n",
                "{\"event\":\"fault\",\"fault\":\"drop\",\"k\":3,\"receiver\":\"b\"}\n",
                "{\"event\":\"fault\",\"fault\":\"crash\",\"k\":3.5,\"vehicle\":\"a\"}\n",
                "{\"event\":\"done\",\"k\":4,\"id\":\"a\"}\n",
            ),
        )
        .unwrap();
        let events = read_events(&path).unwrap();
        let kinds: Vec<_> = events
            .iter()
            .map(|e| e["event"].as_str().unwrap())
            .collect();
        // the launcher's crash record is kept, whatever its `k`
        assert_eq!(kinds, ["spawn", "fault", "done"]);
        assert_eq!(events[1]["fault"], "crash");
        assert_eq!(events[2]["id"], "a");

        // a broken fault record is an error naming the file and line, not skipped
        std::fs::write(
            &path,
            "{\"event\":\"spawn\",\"k\":1}\n{\"event\":\"fault\",\"k\":\n",
        )
        .unwrap();
        let e = read_events(&path).unwrap_err();
        assert!(e.contains("events.jsonl line 2"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_head_reads_escaped_kinds_and_missing_fields() {
        let h = Head::of("{\"event\":\"fa\\u0075lt\",\"receiver\":{\"x\":[1,{\"y\":2}]}}").unwrap();
        assert!(h.is_fault());
        assert_eq!(h.tick(), None);
        let h = Head::of("{\"k\":7}").unwrap();
        assert!(!h.is_fault());
        assert_eq!(h.tick(), Some(7));
        assert_eq!(Head::of("{\"k\":-1.5}").unwrap().tick(), None);
        assert!(Head::of("[1,2]").is_err());
    }
}
