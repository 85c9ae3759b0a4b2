//! `farm bench coordinator` with positional arguments: the same harness
//! (`farm_lab::bench::coordinator`), for scripted sweeps.
//!
//! `cargo run --release -p farm-lab --example coordinator_bench -- WORKERS CONNECTIONS JOBS TASKS THINK_MS`

fn main() {
    let args: Vec<u64> = std::env::args()
        .skip(1)
        .map(|a| a.parse().unwrap_or(0))
        .collect();
    let arg = |i: usize, d: u64| args.get(i).copied().filter(|v| *v > 0).unwrap_or(d);
    let (workers, connections, jobs) = (arg(0, 1000), arg(1, 16), arg(2, 1));
    let (tasks, think) = (arg(3, 20_000), args.get(4).copied().unwrap_or(0));
    match farm_lab::bench::coordinator::run_blocking(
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
