//! `farm status`: one job, every job, or a job followed to its end.

use clap::Args;

use farm_rpc::client::connect;
use farm_rpc::view::JobStateName;
use farm_rpc::view::StatusView;
use farm_schemas::pb::rpc;

use super::super::InputError;
use super::{rpc_err, runtime, Bars, Connect, Role};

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
