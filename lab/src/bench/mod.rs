//! `farm bench STAGE`: one module per stage, each returning a serialisable report whose
//! figures docs/benchmarks.md records.

pub mod coordinator;
pub mod encode;
pub mod job_memory;
pub mod physics;
pub mod read;
pub mod render;
pub mod split;
pub mod train;
pub mod write;

/// Peak resident set size of this process (MiB; `VmHWM`), 0 where /proc does not say.
pub(crate) fn peak_rss_mib() -> f64 {
    proc_status_mib("VmHWM:")
}

/// Resident set size of this process now (MiB; `VmRSS`), 0 where /proc does not say.
pub(crate) fn rss_mib() -> f64 {
    proc_status_mib("VmRSS:")
}

fn proc_status_mib(key: &str) -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with(key))
                .and_then(|l| l.split_whitespace().nth(1)?.parse::<f64>().ok())
        })
        .map_or(0.0, |kb| kb / 1024.0)
}
