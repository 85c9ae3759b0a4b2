//! Bytes a coordinator holds for a job, counted by a global allocator: per task of a submitted
//! job (`Job::new` over a million-scene spec: its task slots and per-scene tallies), and per
//! labelled scene of the demo preset (what a physics-only job's labels cost in memory), beside
//! the admission estimate `Job::memory_estimate` (docs/benchmarks.md, "Coordinator memory").
//! The whole job's resident memory: `farm bench coordinator --job-scenes N`.
//!
//! `cargo run --release -p farm-lab --example job_memory -- SCENES SCENES_PER_TASK`

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;
static LIVE: AtomicUsize = AtomicUsize::new(0);

// SAFETY: every call is forwarded to the system allocator; the counter is only bookkeeping.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        LIVE.fetch_add(l.size(), Ordering::Relaxed);
        // SAFETY: forwards the caller's layout to the system allocator unchanged.
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        LIVE.fetch_sub(l.size(), Ordering::Relaxed);
        // SAFETY: `p` came from `alloc` above with this layout.
        unsafe { System.dealloc(p, l) }
    }
}

#[global_allocator]
static A: Counting = Counting;

fn main() {
    let args: Vec<u64> = std::env::args()
        .skip(1)
        .filter_map(|a| a.parse().ok())
        .collect();
    let scenes = args.first().copied().unwrap_or(1_000_000);
    let per = args.get(1).copied().unwrap_or(4);
    let dir = std::env::temp_dir().join("farm-job-memory");
    let toml = format!(
        "out = {:?}\npreset = \"smoke\"\n[tasks]\nscenes_per_task = {per}\n[generation.tower]\nscenes_per_param = {scenes}\nparams = [3]\n[generation.clutter]\nscenes_per_param = 0\n[generation.jenga]\nscenes_per_param = 0\n",
        dir.display().to_string()
    );
    let spec = match farm_plan::JobSpec::parse_resolved("job", &toml) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("job_memory: {e}");
            std::process::exit(1);
        }
    };
    let before = LIVE.load(Ordering::Relaxed);
    let job = match farm_coordinator::job::Job::new(spec, 1, 0) {
        Ok(j) => j,
        Err(e) => {
            eprintln!("job_memory: {e}");
            std::process::exit(1);
        }
    };
    let bytes = LIVE.load(Ordering::Relaxed) - before;
    let tasks = job.table.counts().total;
    let demo = farm_plan::JobSpec {
        out: Some(dir.display().to_string()),
        ..farm_plan::JobSpec::for_preset("demo")
    }
    .resolve("demo");
    let per_scene = match demo {
        Ok(d) => {
            let n = d.generation.scene_count();
            let before = LIVE.load(Ordering::Relaxed);
            match farm_worker::task_run::run_label(&d.generation, 0, n, 2) {
                Ok(r) => {
                    let kept = LIVE.load(Ordering::Relaxed) - before;
                    drop(r);
                    kept as f64 / n.max(1) as f64
                }
                Err(e) => {
                    eprintln!("job_memory: {e}");
                    std::process::exit(1);
                }
            }
        }
        Err(e) => {
            eprintln!("job_memory: {e}");
            std::process::exit(1);
        }
    };
    println!(
        "{{\"scenes\":{scenes},\"tasks\":{tasks},\"bytes\":{bytes},\"bytes_per_task\":{:.1},\"labelled_bytes_per_scene\":{per_scene:.0}}}",
        bytes as f64 / tasks.max(1) as f64,
    );
}
