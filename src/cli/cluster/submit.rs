//! `farm submit`: a job spec validated here, then submitted.

use std::path::PathBuf;

use clap::Args;

use farm_plan::JobSpec;
use farm_rpc::client::connect;
use farm_schemas::pb::rpc;

use super::super::InputError;
use super::{rpc_err, runtime, Connect, Role};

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
