//! `farm bench coordinator` with positional arguments: the same harness
//! (`farm_lab::bench::coordinator`), for scripted sweeps.
//!
//! `cargo run --release -p farm-lab --example coordinator_bench -- WORKERS CONNECTIONS JOBS TASKS THINK_MS [STATUS_POLLERS SECONDS]`

fn main() {
    let args: Vec<u64> = std::env::args()
        .skip(1)
        .map(|a| a.parse().unwrap_or(0))
        .collect();
    let arg = |i: usize, d: u64| args.get(i).copied().filter(|v| *v > 0).unwrap_or(d);
    let (workers, connections, jobs) = (arg(0, 1000), arg(1, 16), arg(2, 1));
    let (tasks, think) = (arg(3, 20_000), args.get(4).copied().unwrap_or(0));
    let load = farm_lab::bench::coordinator::CoordLoad {
        workers: workers as usize,
        connections: connections as usize,
        jobs: jobs as usize,
        tasks: tasks as u32,
        think_ms: think,
        status_pollers: args.get(5).copied().unwrap_or(0) as usize,
        seconds: args.get(6).copied().unwrap_or(0) as f64,
    };
    match farm_lab::bench::coordinator::run_blocking(&load) {
        Ok(r) => println!("{}", serde_json::to_string(&r).unwrap_or_default()),
        Err(e) => {
            eprintln!("bench: {e}");
            std::process::exit(1);
        }
    }
}
