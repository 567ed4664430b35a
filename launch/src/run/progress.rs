//! The progress of a run on stderr.

use std::path::Path;
use std::time::Instant;

/// The progress of a run on stderr: rewritten in place on a terminal, a
/// plain line every few seconds otherwise.
pub(super) struct Progress {
    end_s: f64,
    vehicles: usize,
    on: bool,
    tty: bool,
    last: Option<Instant>,
    violations: usize,
    events_read: u64,
}

impl Progress {
    pub(super) fn new(end_s: f64, vehicles: usize, on: bool) -> Self {
        use std::io::IsTerminal;
        Self {
            end_s,
            vehicles,
            on,
            tty: std::io::stderr().is_terminal(),
            last: None,
            violations: 0,
            events_read: 0,
        }
    }

    /// At simulated time `t`, with `active` agents running and `done`
    /// reaped; violations are counted from the world's events as they
    /// appear.
    pub(super) fn update(&mut self, t: f64, active: usize, done: usize, run_dir: &Path) {
        if !self.on {
            return;
        }
        let every = if self.tty { 0.25 } else { 5.0 };
        if self.last.is_some_and(|l| l.elapsed().as_secs_f64() < every) {
            return;
        }
        self.last = Some(Instant::now());
        self.count_violations(&run_dir.join("events.jsonl"));
        let line = format!(
            "sim {t:6.1} / {:.0} s  vehicles: {active} active, {done} done of {}  violations: {}",
            self.end_s, self.vehicles, self.violations
        );
        if self.tty {
            let width = 40usize;
            let filled = ((t / self.end_s).clamp(0.0, 1.0) * width as f64) as usize;
            eprint!(
                "\r\x1b[2K[{}{}] {line}",
                "#".repeat(filled),
                " ".repeat(width - filled)
            );
        } else {
            eprintln!("{line}");
        }
    }

    fn count_violations(&mut self, events: &Path) {
        use std::io::{Read, Seek, SeekFrom};
        let Ok(mut f) = std::fs::File::open(events) else {
            return;
        };
        if f.seek(SeekFrom::Start(self.events_read)).is_err() {
            return;
        }
        let mut text = String::new();
        if f.read_to_string(&mut text).is_err() {
            return;
        }
        // only whole lines; a partial last line is read again next time
        let whole = text.rfind('\n').map_or(0, |i| i + 1);
        self.violations += text[..whole].matches("\"event\":\"violation\"").count();
        self.events_read += whole as u64;
    }

    pub(super) fn finish(&self) {
        if self.tty && self.last.is_some() {
            eprintln!();
        }
    }
}
