//! `farm bench coordinator` without the rest of the farm: the same harness
//! (`farm_coordinator::bench`), built from this crate alone (no MuJoCo, no Rapier, no candle), so
//! a release build of it takes minutes, not the whole workspace.
//!
//! `cargo run --release -p farm-coordinator --example bench -- WORKERS CONNECTIONS JOBS TASKS THINK_MS`

fn main() {
    let args: Vec<u64> = std::env::args()
        .skip(1)
        .map(|a| a.parse().unwrap_or(0))
        .collect();
    let arg = |i: usize, d: u64| args.get(i).copied().filter(|v| *v > 0).unwrap_or(d);
    let (workers, connections, jobs) = (arg(0, 1000), arg(1, 16), arg(2, 1));
    let (tasks, think) = (arg(3, 20_000), args.get(4).copied().unwrap_or(0));
    match farm_coordinator::bench::run_blocking(
        workers as usize,
        connections as usize,
        jobs as usize,
        tasks as u32,
        think,
    ) {
        Ok(r) => println!("{}", serde_json::to_string(&r).unwrap_or_default()),
        Err(e) => {
            eprintln!("bench: {e}");
            std::process::exit(1);
        }
    }
}
