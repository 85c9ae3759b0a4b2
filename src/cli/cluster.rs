//! `farm coordinator`, `farm worker`, `farm submit`, `farm status`, `farm cancel` and
//! `farm local`: typed arguments, a tokio runtime, and calls into `farm-coordinator`.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::Duration;

use clap::Args;
use indicatif::{MultiProgress, ProgressBar, ProgressStyle};

use farm_agent::{self as agent, AgentConfig};
use farm_coordinator::core::Limits;
use farm_coordinator::local::{run_local, LocalConfig, LocalOutcome};
use farm_coordinator::server::{start, ServerConfig, TlsFiles, Tokens};
use farm_dataset::Location;
use farm_plan::JobSpec;
use farm_rpc::client::{connect, ClientConfig};
use farm_rpc::view::JobStateName;
use farm_rpc::view::StatusView;
use farm_schemas::pb::rpc;

use super::InputError;

fn runtime() -> anyhow::Result<tokio::runtime::Runtime> {
    Ok(tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()?)
}

/// A token from `file`, else from the environment variable `env` (never a command-line value:
/// it would show in `ps`). An empty token is an error, not "no token".
fn token(file: &Option<PathBuf>, env: &str) -> anyhow::Result<Option<String>> {
    if let Some(f) = file {
        let t = std::fs::read_to_string(f).map_err(|e| anyhow::anyhow!("{}: {e}", f.display()))?;
        let t = t.trim().to_string();
        if t.is_empty() {
            return Err(InputError(format!("{}: the token file is empty", f.display())).into());
        }
        return Ok(Some(t));
    }
    match std::env::var(env) {
        Ok(t) if t.trim().is_empty() => Err(InputError(format!("${env} is set but empty")).into()),
        Ok(t) => Ok(Some(t.trim().to_string())),
        Err(_) => Ok(None),
    }
}

/// Which credential a client presents.
#[derive(Debug, Clone, Copy)]
enum Role {
    Operator,
    Worker,
}

impl Role {
    fn env(self) -> &'static str {
        match self {
            Role::Operator => "FARM_OPERATOR_TOKEN",
            Role::Worker => "FARM_WORKER_TOKEN",
        }
    }
}

/// How to reach a coordinator.
#[derive(Debug, Args)]
pub struct Connect {
    /// Coordinator address, e.g. http://10.0.0.5:7070 (https:// with --ca).
    #[arg(
        long,
        env = "FARM_COORDINATOR",
        default_value = "http://127.0.0.1:7070"
    )]
    coordinator: String,
    /// File holding the bearer token (default: $FARM_OPERATOR_TOKEN for submit, status and
    /// cancel; $FARM_WORKER_TOKEN for a worker).
    #[arg(long, value_name = "FILE")]
    token_file: Option<PathBuf>,
    /// CA certificate (PEM) for a TLS coordinator.
    #[arg(long, value_name = "PEM")]
    ca: Option<PathBuf>,
}

impl Connect {
    fn config(&self, role: Role) -> anyhow::Result<ClientConfig> {
        Ok(ClientConfig {
            endpoint: self.coordinator.clone(),
            token: token(&self.token_file, role.env())?,
            ca: self.ca.clone(),
        })
    }
}

/// Arguments of `farm coordinator`.
#[derive(Debug, Args)]
pub struct CoordinatorArgs {
    /// gRPC address.
    #[arg(long, default_value = "127.0.0.1:7070")]
    listen: SocketAddr,
    /// Directory of the durable state (SQLite).
    #[arg(long, value_name = "DIR", default_value = "farm-state")]
    state: PathBuf,
    /// Prometheus /metrics address (loopback unless --metrics-public).
    #[arg(long)]
    metrics: Option<SocketAddr>,
    /// Serve /metrics on a non-loopback address (it carries no credentials check).
    #[arg(long)]
    metrics_public: bool,
    /// The web console's own address (loopback unless --console-public); it is also at
    /// /console on the --metrics listener when that is loopback (or, with tokens,
    /// --console-public is given).
    #[arg(long, value_name = "ADDR")]
    console: Option<SocketAddr>,
    /// Serve the console on a non-loopback address (it needs tokens; put TLS in front of it,
    /// since the login form carries the operator token).
    #[arg(long)]
    console_public: bool,
    /// File holding the operator token: submit, cancel, status (default: $FARM_OPERATOR_TOKEN).
    #[arg(long, value_name = "FILE")]
    operator_token_file: Option<PathBuf>,
    /// File holding the worker token: register, lease, heartbeat, complete, fail (default:
    /// $FARM_WORKER_TOKEN).
    #[arg(long, value_name = "FILE")]
    worker_token_file: Option<PathBuf>,
    /// A directory or s3://bucket/prefix, gs://bucket/prefix jobs may write under
    /// (repeatable; a job whose `out` falls under none is refused).
    #[arg(long = "allow-out", value_name = "DIR|URL")]
    allow_out: Vec<String>,
    /// Most scenes one job may ask for.
    #[arg(long, default_value_t = 1_000_000)]
    max_scenes_per_job: u64,
    /// Most jobs running at once.
    #[arg(long, default_value_t = 32)]
    max_running_jobs: usize,
    /// Memory the running jobs may hold together (MiB, by each job's admission estimate: about
    /// 4 KiB per scene); the default fits a 2 GiB pod.
    #[arg(long, value_name = "MIB", default_value_t = farm_coordinator::core::DEFAULT_MEMORY_BUDGET_MIB)]
    memory_budget_mib: u64,
    /// Most workers registered at once (silent ones are forgotten after a minute).
    #[arg(long, default_value_t = 10_000)]
    max_workers: usize,
    /// Most leases one worker holds at once (0: twice the threads it registered with).
    #[arg(long, default_value_t = 0)]
    max_leases_per_worker: u32,
    /// Longest one attempt may hold its lease, heartbeats or not (seconds); past it the task
    /// is retried as a failure.
    #[arg(long, value_name = "S", default_value_t = 6 * 3600)]
    max_attempt_s: u64,
    /// TLS certificate chain (PEM); with --tls-key.
    #[arg(long, requires = "tls_key")]
    tls_cert: Option<PathBuf>,
    /// TLS private key (PEM).
    #[arg(long, requires = "tls_cert")]
    tls_key: Option<PathBuf>,
    /// Allow a non-loopback address without tokens.
    #[arg(long)]
    insecure: bool,
}

/// Runs `farm coordinator` until SIGINT or SIGTERM.
pub fn coordinator(args: CoordinatorArgs) -> anyhow::Result<()> {
    let operator = token(&args.operator_token_file, Role::Operator.env())?;
    let worker = token(&args.worker_token_file, Role::Worker.env())?;
    let tokens = match (operator, worker) {
        (None, None) => Tokens::none(),
        (Some(o), Some(w)) => Tokens::new(o, w).map_err(|e| InputError(e.to_string()))?,
        _ => {
            return Err(InputError(
                "give both --operator-token-file and --worker-token-file (or FARM_OPERATOR_TOKEN and FARM_WORKER_TOKEN), or neither".into(),
            )
            .into())
        }
    };
    let allow_out = args
        .allow_out
        .iter()
        .map(|a| Location::parse(a).map_err(|e| InputError(format!("--allow-out: {e}"))))
        .collect::<Result<Vec<_>, _>>()?;
    if allow_out.is_empty() {
        return Err(InputError(
            "--allow-out DIR|s3://bucket/prefix: give at least one output root jobs may write under".into(),
        )
        .into());
    }
    let cfg = ServerConfig {
        listen: args.listen,
        state_dir: args.state,
        tokens,
        tls: match (args.tls_cert, args.tls_key) {
            (Some(cert), Some(key)) => Some(TlsFiles { cert, key }),
            _ => None,
        },
        metrics: args.metrics,
        metrics_public: args.metrics_public,
        console: args.console,
        console_public: args.console_public,
        insecure: args.insecure,
        allow_out,
        limits: Limits {
            max_scenes_per_job: args.max_scenes_per_job,
            max_running_jobs: args.max_running_jobs,
            memory_budget: args.memory_budget_mib.saturating_mul(1 << 20),
            max_workers: args.max_workers,
            max_leases_per_worker: args.max_leases_per_worker,
            max_attempt_ms: args.max_attempt_s.saturating_mul(1000),
        },
    };
    runtime()?.block_on(async move {
        let server = start(cfg).await?;
        eprintln!("coordinator listening on {}", server.addr);
        if let Some(m) = server.metrics_addr {
            eprintln!("metrics on http://{m}/metrics");
            if server.console_on_metrics {
                eprintln!("console on http://{m}/console");
            }
        }
        if let Some(c) = server.console_addr {
            eprintln!("console on http://{c}/console");
        }
        shutdown_signal().await;
        server.stop().await?;
        Ok(())
    })
}

async fn shutdown_signal() {
    use tokio::signal::unix::{signal, SignalKind};
    let mut term = match signal(SignalKind::terminate()) {
        Ok(s) => s,
        Err(_) => {
            let _ = tokio::signal::ctrl_c().await;
            return;
        }
    };
    tokio::select! {
        _ = tokio::signal::ctrl_c() => {}
        _ = term.recv() => {}
    }
}

/// Arguments of `farm worker`.
#[derive(Debug, Args)]
pub struct WorkerArgs {
    #[command(flatten)]
    connect: Connect,
    /// Threads for label tasks.
    #[arg(long, default_value_t = 1)]
    threads: usize,
    /// Name in the coordinator's logs.
    #[arg(long)]
    name: Option<String>,
    /// Exit after the coordinator has been unreachable this many seconds.
    #[arg(long, default_value_t = 60)]
    give_up_s: u64,
}

/// Runs `farm worker` until SIGTERM/SIGINT (its lease is handed back).
pub fn worker(args: WorkerArgs) -> anyhow::Result<()> {
    farm_worker::failpoint::check_env()?;
    let cfg = AgentConfig {
        client: args.connect.config(Role::Worker)?,
        name: args
            .name
            .unwrap_or_else(|| format!("worker-{}", std::process::id())),
        threads: args.threads.max(1),
        give_up_after: Duration::from_secs(args.give_up_s),
    };
    runtime()?.block_on(async move {
        let (tx, rx) = tokio::sync::watch::channel(false);
        tokio::spawn(async move {
            shutdown_signal().await;
            let _ = tx.send(true);
        });
        let stats = agent::run(cfg, rx).await?;
        eprintln!(
            "worker stopped: {} completed, {} refused, {} failed, {} handed back",
            stats.completed, stats.refused, stats.failed, stats.handed_back
        );
        Ok(())
    })
}

/// Arguments of `farm submit`.
#[derive(Debug, Args)]
pub struct SubmitArgs {
    /// The job spec (TOML).
    job: PathBuf,
    #[command(flatten)]
    connect: Connect,
    /// Continue an unfinished job for the same output.
    #[arg(long)]
    resume: bool,
    /// Share of leases against the other running jobs (1 to 100).
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=100))]
    priority: u32,
}

/// Runs `farm submit`: validates locally first, then submits.
pub fn submit(args: SubmitArgs) -> anyhow::Result<()> {
    let text = std::fs::read_to_string(&args.job)
        .map_err(|e| InputError(format!("{}: {e}", args.job.display())))?;
    JobSpec::parse_resolved(&args.job.display().to_string(), &text)
        .map_err(|e| InputError(e.to_string()))?;
    runtime()?.block_on(async move {
        let mut c = connect(&args.connect.config(Role::Operator)?).await?;
        let r = c
            .submit(rpc::SubmitRequest {
                spec_toml: text,
                resume: args.resume,
                priority: args.priority,
            })
            .await
            .map_err(rpc_err)?
            .into_inner();
        println!(
            "job {} {}",
            r.job_id,
            if r.resumed { "resumed" } else { "submitted" }
        );
        Ok(())
    })
}

fn rpc_err(s: tonic::Status) -> anyhow::Error {
    if s.code() == tonic::Code::InvalidArgument {
        InputError(s.message().to_string()).into()
    } else {
        anyhow::anyhow!("{:?}: {}", s.code(), s.message())
    }
}

/// Arguments of `farm status`.
#[derive(Debug, Args)]
pub struct StatusArgs {
    /// The job (default: every job, one line each).
    job: Option<u64>,
    #[command(flatten)]
    connect: Connect,
    /// Keep watching until the job ends.
    #[arg(long)]
    watch: bool,
}

fn pb_view(s: rpc::JobStatus) -> anyhow::Result<StatusView> {
    Ok(StatusView::try_from(s)?)
}

/// An error for a listed job that failed, or lost tasks to quarantine (whether over or still
/// running), so `farm status` exits 1; a cancelled job is an operator's choice and is not one.
fn check_listed(s: &StatusView) -> anyhow::Result<()> {
    match s.state {
        JobStateName::Failed => Err(anyhow::anyhow!("job {} failed: {}", s.job, s.error)),
        JobStateName::Incomplete => Err(anyhow::anyhow!(
            "job {} is incomplete: its dataset lacks the quarantined tasks' data",
            s.job
        )),
        _ if s.quarantined > 0 => Err(anyhow::anyhow!(
            "job {} ({}): {} tasks quarantined",
            s.job,
            s.state,
            s.quarantined
        )),
        _ => Ok(()),
    }
}

/// An error for a job that ended without a whole dataset (exit status 1).
fn check_over(s: &StatusView) -> anyhow::Result<()> {
    match s.state {
        JobStateName::Finished => Ok(()),
        JobStateName::Incomplete => Err(anyhow::anyhow!(
            "job {} incomplete: {} tasks quarantined (see the manifest's `quarantined`)",
            s.job,
            s.quarantined
        )),
        JobStateName::Failed => Err(anyhow::anyhow!("job {} failed: {}", s.job, s.error)),
        JobStateName::Cancelled => Err(anyhow::anyhow!("job {} was cancelled", s.job)),
        JobStateName::Labelling | JobStateName::Rendering | JobStateName::Publishing => Ok(()),
    }
}

/// Runs `farm status`.
pub fn status(args: StatusArgs) -> anyhow::Result<()> {
    runtime()?.block_on(async move {
        let mut c = connect(&args.connect.config(Role::Operator)?).await?;
        let Some(job) = args.job else {
            if args.watch {
                return Err(InputError("farm status --watch needs a job".into()).into());
            }
            let jobs = c
                .list_jobs(rpc::ListJobsRequest {})
                .await
                .map_err(rpc_err)?
                .into_inner()
                .jobs;
            if jobs.is_empty() {
                println!("no jobs");
            }
            let mut bad = Vec::new();
            for j in jobs {
                let s = pb_view(j)?;
                let (done, total) = s
                    .phases
                    .iter()
                    .fold((0, 0), |(d, t), p| (d + p.done, t + p.total));
                println!(
                    "job {:>4}  {:<11} {:>6}/{:<6} tasks  {} quarantined  priority {}  {}",
                    s.job, s.state, done, total, s.quarantined, s.priority, s.out
                );
                if let Err(e) = check_listed(&s) {
                    bad.push(e.to_string());
                }
            }
            // Failures show in the exit status, not only in the text (exit 1).
            return match bad.as_slice() {
                [] => Ok(()),
                [one] => Err(anyhow::anyhow!("{one}")),
                many => Err(anyhow::anyhow!(
                    "{} jobs failed or lost tasks:\n{}",
                    many.len(),
                    many.join("\n")
                )),
            };
        };
        if !args.watch {
            let s = pb_view(
                c.status(rpc::StatusRequest { job_id: job })
                    .await
                    .map_err(rpc_err)?
                    .into_inner(),
            )?;
            print_status(&s);
            return check_listed(&s);
        }
        let mut stream = c
            .watch(rpc::WatchRequest {
                job_id: job,
                interval_ms: 250,
            })
            .await
            .map_err(rpc_err)?
            .into_inner();
        let bars = Bars::new();
        let mut last = None;
        while let Some(s) = stream.message().await.map_err(rpc_err)? {
            let v = pb_view(s)?;
            bars.update(&v);
            last = Some(v);
        }
        drop(bars);
        match last {
            Some(v) => check_over(&v),
            None => Ok(()),
        }
    })
}

fn print_status(s: &StatusView) {
    println!(
        "job {}: {} ({} workers, priority {}) → {}",
        s.job, s.state, s.workers, s.priority, s.out
    );
    for p in &s.phases {
        println!(
            "  {:<6} {:>6}/{:<6} done, {} running, {} quarantined, {:.1} s",
            p.name, p.done, p.total, p.running, p.quarantined, p.elapsed_s
        );
    }
    if !s.error.is_empty() {
        println!("  error: {}", s.error);
    }
}

/// Arguments of `farm cancel`.
#[derive(Debug, Args)]
pub struct CancelArgs {
    /// The job.
    job: u64,
    #[command(flatten)]
    connect: Connect,
}

/// Runs `farm cancel`.
pub fn cancel(args: CancelArgs) -> anyhow::Result<()> {
    runtime()?.block_on(async move {
        let mut c = connect(&args.connect.config(Role::Operator)?).await?;
        let r = c
            .cancel(rpc::CancelRequest { job_id: args.job })
            .await
            .map_err(rpc_err)?
            .into_inner();
        println!(
            "job {} {}",
            args.job,
            if r.cancelled {
                "cancelled"
            } else {
                "already over"
            }
        );
        Ok(())
    })
}

/// Progress bars per phase, with rate and ETA.
struct Bars {
    _multi: MultiProgress,
    label: ProgressBar,
    shard: ProgressBar,
}

impl Bars {
    fn new() -> Self {
        let multi = MultiProgress::new();
        let style = ProgressStyle::with_template(
            "{prefix:>7} [{bar:30}] {pos}/{len} tasks {per_sec} eta {eta} {msg}",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> ");
        let label = multi.add(
            ProgressBar::new(0)
                .with_style(style.clone())
                .with_prefix("label"),
        );
        let shard = multi.add(ProgressBar::new(0).with_style(style).with_prefix("render"));
        Bars {
            _multi: multi,
            label,
            shard,
        }
    }

    fn update(&self, s: &StatusView) {
        for (p, bar) in s.phases.iter().zip([&self.label, &self.shard]) {
            bar.set_length(p.total);
            bar.set_position(p.done);
            bar.set_message(format!(
                "{} running, {} quarantined, {} workers",
                p.running, p.quarantined, s.workers
            ));
        }
        if s.is_over() {
            self.label.finish();
            self.shard.finish();
        }
    }
}

/// Arguments of `farm local`.
#[derive(Debug, Args)]
pub struct LocalArgs {
    /// Preset job: smoke, demo or thesis.
    #[arg(long, conflicts_with = "job")]
    preset: Option<String>,
    /// A job spec (TOML) instead of a preset.
    #[arg(long, value_name = "JOB.toml")]
    job: Option<PathBuf>,
    /// Output directory, or s3://bucket/prefix, gs://bucket/prefix (overrides the spec's `out`).
    #[arg(long, value_name = "DIR|URL")]
    out: Option<String>,
    /// Where the coordinator keeps its state and the worker logs [default: <out>/.farm; for an
    /// object-store output .farm-state/... in the current directory].
    #[arg(long, value_name = "DIR")]
    state: Option<PathBuf>,
    /// Job seed (overrides the spec's).
    #[arg(long)]
    seed: Option<u64>,
    /// Worker processes (default: one per core).
    #[arg(long)]
    workers: Option<usize>,
    /// Threads per worker for label tasks.
    #[arg(long, default_value_t = 1)]
    threads: usize,
    /// Continue the unfinished job recorded in the output directory.
    #[arg(long)]
    resume: bool,
    /// Print the final summary as JSON.
    #[arg(long)]
    json: bool,
}

/// Runs `farm local`.
pub fn local(args: LocalArgs) -> anyhow::Result<()> {
    let mut job = match &args.job {
        Some(file) => JobSpec::read(file).map_err(|e| InputError(e.to_string()))?,
        None => JobSpec::for_preset(
            args.preset
                .as_deref()
                .unwrap_or(farm_plan::job_spec::DEFAULT_PRESET),
        ),
    };
    if args.out.is_some() {
        job.out = args.out.clone();
    }
    if job.out.is_none() {
        return Err(
            InputError("farm local needs --out DIR (or a job file with `out`)".into()).into(),
        );
    }
    if args.seed.is_some() {
        job.seed = args.seed;
    }
    let shown = args.job.as_ref().map_or_else(
        || super::job_args::COMMAND_LINE.to_string(),
        |p| p.display().to_string(),
    );
    let spec = job.resolve(&shown).map_err(|e| InputError(e.to_string()))?;
    let workers = args
        .workers
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    if workers == 0 || workers > 256 {
        return Err(InputError("--workers: expected 1 to 256".into()).into());
    }
    let out = spec.out.clone();
    let cfg = LocalConfig {
        spec,
        workers,
        threads: args.threads,
        resume: args.resume,
        state_dir: args.state.clone(),
        exe: std::env::current_exe()?,
    };
    let bars = Bars::new();
    let outcome = runtime()?
        .block_on(run_local(cfg, |s| bars.update(s), async {
            let _ = tokio::signal::ctrl_c().await;
        }))
        .map_err(|e| match e {
            farm_coordinator::CoordError::Spec { .. } => InputError(e.to_string()).into(),
            e => anyhow::Error::from(e),
        })?;
    drop(bars);
    match outcome {
        LocalOutcome::Finished {
            manifest,
            elapsed,
            phases,
        }
        | LocalOutcome::Incomplete {
            manifest,
            elapsed,
            phases,
        } => {
            if args.json {
                println!("{}", serde_json::to_string_pretty(&*manifest)?);
            } else {
                print_summary(&manifest, elapsed, &phases, &out);
            }
            if manifest.quarantined.is_empty() {
                return Ok(());
            }
            Err(anyhow::anyhow!(
                "job incomplete: {} tasks quarantined; the dataset at {out} lacks their data",
                manifest.quarantined.len()
            ))
        }
        LocalOutcome::Cancelled => Err(anyhow::anyhow!("job cancelled")),
        LocalOutcome::Interrupted => {
            eprintln!(
                "stopped: leases handed back, nothing half-published; finish with the same command and --resume"
            );
            Err(anyhow::anyhow!("interrupted"))
        }
        LocalOutcome::Failed(e) => Err(anyhow::anyhow!("job failed: {e}")),
    }
}

fn print_summary(
    m: &farm_dataset::Manifest,
    elapsed: Duration,
    phases: &[(String, f64)],
    out: &Location,
) {
    let scenes: u64 = m
        .labelling
        .get("kinds")
        .and_then(|k| k.as_object())
        .map_or(0, |k| {
            k.values().filter_map(|v| v.get("scenes")?.as_u64()).sum()
        });
    super::inspect::print_manifest(m);
    let secs = elapsed.as_secs_f64();
    let phase_text: Vec<String> = phases
        .iter()
        .map(|(n, s)| format!("{n} {s:.1} s"))
        .collect();
    println!(
        "{scenes} scenes, {} scenarios in {secs:.1} s ({:.1} scenarios/s; {})",
        m.total_scenarios,
        m.total_scenarios as f64 / secs.max(1e-9),
        phase_text.join(", ")
    );
    if !m.quarantined.is_empty() {
        println!("quarantined ({}):", m.quarantined.len());
        for q in &m.quarantined {
            println!("  {q}");
        }
    }
    let has_labels = farm_dataset::Store::open(out)
        .and_then(|s| s.size("labels.jsonl"))
        .is_ok_and(|n| n.is_some());
    if has_labels {
        let labelled: u64 = m
            .labelling
            .get("kinds")
            .and_then(|k| k.as_object())
            .map_or(0, |k| {
                k.values()
                    .filter_map(|v| v.get("scenarios")?.as_u64())
                    .sum()
            });
        println!(
            "labels only: {labelled} scenarios in {}",
            out.join("labels.jsonl")
        );
    }
    println!("dataset: {out}");
}
