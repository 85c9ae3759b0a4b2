//! The task documents and results on the wire: the farm's own types (`farm_plan::task_doc`,
//! the resolved generation and render settings, scenes and labels) to their protobuf messages
//! and back. Every field is carried exactly (an `f64` as a `double`, or in the settings' JSON
//! as its shortest round-trip decimal; an unset option as an unset field), so a shard written
//! from a decoded task is the shard its plan fixed; decoding checks every enum, array length
//! and required message and names the field at fault.

mod labels;
mod settings;

use farm_dataset::Location;
use farm_plan::shard_plan::ShardTask;
use farm_plan::task_doc::{LabelResult, ShardResult, TaskDoc, TaskResult};
use farm_schemas::pb::rpc;

use crate::error::{Result, RpcError};
use labels::{
    outcome_from_pb, outcome_to_pb, shard_scene_from_pb, shard_scene_to_pb, split_from_pb,
    split_to_pb,
};
pub use settings::{generation_from_pb, generation_to_pb, render_from_pb, render_to_pb};

/// What errors name as the message's source.
const SOURCE: &str = "message";

fn bad(field: &str, message: impl Into<String>) -> RpcError {
    RpcError::Protocol(format!("{field}: {}", message.into()))
}

fn schema(e: farm_schemas::SchemaError) -> RpcError {
    RpcError::Protocol(e.to_string())
}

fn need<'a, T>(v: &'a Option<T>, field: &str) -> Result<&'a T> {
    v.as_ref().ok_or_else(|| bad(field, "missing"))
}

// ---- task documents and results ----

/// A leased task's document as it goes on the wire.
pub fn task_to_pb(doc: &TaskDoc) -> rpc::lease::Task {
    match doc {
        TaskDoc::Label {
            generation,
            first,
            count,
        } => rpc::lease::Task::Label(rpc::LabelTask {
            generation: Some(generation_to_pb(generation)),
            first: *first,
            count: *count,
        }),
        TaskDoc::Shard {
            generation,
            render,
            tmp,
            task,
        } => rpc::lease::Task::Shard(rpc::ShardTask {
            generation: Some(generation_to_pb(generation)),
            render: Some(render_to_pb(render)),
            tmp: tmp.to_string(),
            plan: Some(rpc::ShardPlan {
                split: split_to_pb(task.split) as i32,
                index: task.index,
                path: task.path.clone(),
                scenes: task.scenes.iter().map(shard_scene_to_pb).collect(),
            }),
        }),
    }
}

/// A leased task's document from the wire; `None` (a lease without one) is an error.
pub fn task_from_pb(task: Option<&rpc::lease::Task>) -> Result<TaskDoc> {
    match task {
        Some(rpc::lease::Task::Label(t)) => Ok(TaskDoc::Label {
            generation: generation_from_pb(need(&t.generation, "task.generation")?)?,
            first: t.first,
            count: t.count,
        }),
        Some(rpc::lease::Task::Shard(t)) => {
            let plan = need(&t.plan, "task.plan")?;
            let mut scenes = Vec::with_capacity(plan.scenes.len());
            for (i, s) in plan.scenes.iter().enumerate() {
                scenes.push(shard_scene_from_pb(s, &format!("task.plan.scenes[{i}]"))?);
            }
            Ok(TaskDoc::Shard {
                generation: generation_from_pb(need(&t.generation, "task.generation")?)?,
                render: render_from_pb(need(&t.render, "task.render")?)?,
                tmp: Location::parse(&t.tmp).map_err(|e| bad("task.tmp", e.to_string()))?,
                task: ShardTask {
                    split: split_from_pb(plan.split, "task.plan.split")?,
                    index: plan.index,
                    path: plan.path.clone(),
                    scenes,
                },
            })
        }
        None => Err(bad("task", "missing")),
    }
}

/// A task's result as it goes on the wire.
pub fn result_to_pb(result: &TaskResult) -> rpc::complete_request::Result {
    match result {
        TaskResult::Label(r) => rpc::complete_request::Result::Label(rpc::LabelResult {
            outcomes: r.outcomes.iter().map(outcome_to_pb).collect(),
        }),
        TaskResult::Shard(r) => rpc::complete_request::Result::Shard(rpc::ShardResult {
            bytes: r.bytes,
            sha256: r.sha256.clone(),
            scenarios: r.scenarios,
            positives: r.positives,
        }),
    }
}

/// A task's result from the wire; `None` (a completion without one) is an error.
pub fn result_from_pb(result: Option<&rpc::complete_request::Result>) -> Result<TaskResult> {
    match result {
        Some(rpc::complete_request::Result::Label(r)) => {
            let mut outcomes = Vec::with_capacity(r.outcomes.len());
            for (i, o) in r.outcomes.iter().enumerate() {
                outcomes.push(outcome_from_pb(o, &format!("result.outcomes[{i}]"))?);
            }
            Ok(TaskResult::Label(LabelResult { outcomes }))
        }
        Some(rpc::complete_request::Result::Shard(r)) => Ok(TaskResult::Shard(ShardResult {
            bytes: r.bytes,
            sha256: r.sha256.clone(),
            scenarios: r.scenarios,
            positives: r.positives,
        })),
        None => Err(bad("result", "missing")),
    }
}

#[cfg(test)]
mod tests;
