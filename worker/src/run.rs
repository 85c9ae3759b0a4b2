//! Running a job's scenes on N threads and handing results back in scene order, so output is
//! the same whatever the thread count.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc;

use crate::label::label_source;
use farm_plan::spec::{GenSpec, SceneSource};
use farm_plan::SceneOutcome;

/// Labels `sources` on `threads` worker threads and calls `sink` with each outcome in order.
/// `sink` runs on the calling thread; returning an error stops the run early.
pub fn run_scenes<E>(
    spec: &GenSpec,
    sources: &[SceneSource],
    threads: usize,
    mut sink: impl FnMut(SceneOutcome) -> Result<(), E>,
) -> Result<(), E> {
    let threads = threads.clamp(1, sources.len().max(1));
    let next = AtomicUsize::new(0);
    let stop = std::sync::atomic::AtomicBool::new(false);
    std::thread::scope(|scope| {
        let (tx, rx) = mpsc::channel::<(usize, SceneOutcome)>();
        for _ in 0..threads {
            let tx = tx.clone();
            let (next, stop) = (&next, &stop);
            scope.spawn(move || loop {
                if stop.load(Ordering::Relaxed) {
                    break;
                }
                let i = next.fetch_add(1, Ordering::Relaxed);
                let Some(source) = sources.get(i) else { break };
                if tx.send((i, label_source(spec, source))).is_err() {
                    break;
                }
            });
        }
        drop(tx);
        // Results arrive in completion order; release them in index order.
        let mut pending = BTreeMap::new();
        let mut want = 0usize;
        for (i, outcome) in rx {
            pending.insert(i, outcome);
            while let Some(o) = pending.remove(&want) {
                want += 1;
                if let Err(e) = sink(o) {
                    stop.store(true, Ordering::Relaxed);
                    return Err(e);
                }
            }
        }
        debug_assert!(pending.is_empty());
        Ok(())
    })
}
