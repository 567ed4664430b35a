//! What the agent process uses: its peak memory, and the processor time
//! of the thread that decides, to tell a decision's work from its wait for
//! one of the machine's cores.
//!
//! A decision's wall time (odometry in to command out) counts the time the
//! process waited for a core: with 70 processes on 2 cores that wait is
//! most of a slow decision's time. This thread's CPU clock
//! (`CLOCK_THREAD_CPUTIME_ID`, which the kernel brings up to date when it
//! is read) counts only the work. The agent's loop runs on the thread that
//! blocks on its runtime, so one thread's clock covers it.

use nix::time::{clock_gettime, ClockId};

/// This thread's CPU time (µs) so far; `None` where the clock cannot be
/// read (not on Linux, or a kernel without it).
pub fn thread_cpu_us() -> Option<u64> {
    let t = clock_gettime(ClockId::CLOCK_THREAD_CPUTIME_ID).ok()?;
    let s = u64::try_from(t.tv_sec()).ok()?;
    let ns = u64::try_from(t.tv_nsec()).ok()?;
    Some(s * 1_000_000 + ns / 1_000)
}

/// This process's peak resident memory (kB), from `/proc/self/status`
/// (`VmHWM`); `None` where that does not exist.
pub fn peak_rss_kb() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.split_whitespace().next())
        .and_then(|v| v.parse().ok())
}

/// This process's memory now (kB), split as the kernel counts it:
/// resident anonymous pages (its own heap and stacks), resident file pages
/// (mostly the binary's code, which every process of a run maps from the
/// same file and the machine holds once), and the proportional set size
/// (each shared page divided among the processes that map it). `None`
/// where `/proc` does not say.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Memory {
    pub rss_anon_kb: Option<u64>,
    pub rss_file_kb: Option<u64>,
    pub pss_kb: Option<u64>,
}

/// [`Memory`] of this process now.
pub fn memory_now() -> Memory {
    let field = |text: &str, name: &str| {
        text.lines()
            .find_map(|l| l.strip_prefix(name))
            .and_then(|v| v.split_whitespace().next())
            .and_then(|v| v.parse().ok())
    };
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    let rollup = std::fs::read_to_string("/proc/self/smaps_rollup").unwrap_or_default();
    Memory {
        rss_anon_kb: field(&status, "RssAnon:"),
        rss_file_kb: field(&status, "RssFile:"),
        pss_kb: field(&rollup, "Pss:"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_memory_splits_into_parts_no_larger_than_the_peak() {
        let m = memory_now();
        let peak = peak_rss_kb().expect("VmHWM is readable here");
        let (anon, file, pss) = (
            m.rss_anon_kb.unwrap(),
            m.rss_file_kb.unwrap(),
            m.pss_kb.unwrap(),
        );
        // (the kernel keeps these counters per thread and adds them up
        // lazily, so they agree only to within some pages: 1 MB allowed)
        const SLACK_KB: u64 = 1024;
        assert!(anon > 0 && file > 0 && pss > 0, "{m:?}");
        assert!(
            anon + file <= peak + SLACK_KB,
            "{m:?} against a peak of {peak} kB"
        );
        assert!(pss <= anon + file + SLACK_KB, "{m:?}");
    }

    #[test]
    fn the_thread_clock_counts_work_and_not_sleep() {
        let Some(before) = thread_cpu_us() else {
            panic!("CLOCK_THREAD_CPUTIME_ID is not readable here");
        };
        // asleep: next to no CPU time
        std::thread::sleep(std::time::Duration::from_millis(30));
        let slept = thread_cpu_us().unwrap_or(0) - before;
        assert!(slept < 10_000, "asleep for 30 ms, yet {slept} µs of CPU");
        // at work: the clock moves (5 ms of CPU, however loaded the
        // machine, within a generous deadline)
        let began = std::time::Instant::now();
        let mut x = 0u64;
        let mut worked = 0;
        while worked < 5_000 && began.elapsed() < std::time::Duration::from_secs(20) {
            for _ in 0..10_000 {
                x = std::hint::black_box(x.wrapping_mul(6364136223846793005).wrapping_add(1));
            }
            worked = thread_cpu_us().unwrap_or(0) - before - slept;
        }
        assert!(worked >= 5_000, "busy for 20 s, yet {worked} µs of CPU");
    }
}
