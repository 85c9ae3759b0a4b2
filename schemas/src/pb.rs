//! Protobuf messages compiled from `proto/` (generated code) and the descriptor set shards embed.

/// The farm's own messages (`farm.v1`).
#[allow(clippy::all, missing_docs)]
pub mod farm {
    include!(concat!(env!("OUT_DIR"), "/farm.v1.rs"));
}

/// Foxglove's well-known image and scene messages (the subset the farm writes).
#[allow(clippy::all, missing_docs)]
pub mod foxglove {
    include!(concat!(env!("OUT_DIR"), "/foxglove.rs"));
}

/// The coordinator's gRPC service (`farm.coordinator.v1`), with client and server stubs.
#[cfg(feature = "rpc")]
#[allow(clippy::all, missing_docs)]
pub mod rpc {
    include!(concat!(env!("OUT_DIR"), "/farm.coordinator.v1.rs"));
}

/// Version of the worker–coordinator protocol, checked at registration; bumped on any
/// incompatible change of the service or its task documents. 4: typed task documents,
/// results and job summaries (was JSON inside the messages). 5: the label ensemble in the
/// task document and `p_safe` in results (a worker of 4 would drop both silently). 6: the
/// labeller's speed techniques in the task document (required: a worker of 5 ignores them).
/// 7: the referee judges by displacement unless `cross_check_rule` (a worker of 6 would apply
/// the rule to every cross-check). 8: a deletion's own step and rest test in the task
/// document (a worker of 7 would label deletions at the physics step). 9: settings travel in
/// their stored JSON form and labels as the farm.v1 messages (the messages changed shape).
pub const PROTOCOL_VERSION: u32 = 9;

/// FileDescriptorSet of every file in `proto/` and its imports, protobuf-encoded: what an MCAP
/// schema record with encoding `protobuf` carries.
pub const DESCRIPTOR_SET: &[u8] = include_bytes!(concat!(env!("OUT_DIR"), "/descriptor_set.bin"));

/// Full names of the schemas shards use.
pub const SCENARIO_SCHEMA: &str = "farm.v1.Scenario";
/// Foxglove's raw image schema.
pub const RAW_IMAGE_SCHEMA: &str = "foxglove.RawImage";
/// Foxglove's 3D scene schema.
pub const SCENE_UPDATE_SCHEMA: &str = "foxglove.SceneUpdate";

#[cfg(test)]
mod tests {
    use super::*;
    use prost::Message;

    #[test]
    fn descriptor_set_holds_every_schema_and_its_imports() {
        let fds = prost_types::FileDescriptorSet::decode(DESCRIPTOR_SET).unwrap();
        let names: Vec<String> = fds
            .file
            .iter()
            .flat_map(|f| {
                let pkg = f.package().to_string();
                f.message_type
                    .iter()
                    .map(move |m| format!("{pkg}.{}", m.name()))
            })
            .collect();
        for want in [
            SCENARIO_SCHEMA,
            RAW_IMAGE_SCHEMA,
            SCENE_UPDATE_SCHEMA,
            "google.protobuf.Timestamp",
        ] {
            assert!(
                names.iter().any(|n| n == want),
                "{want} missing from {names:?}"
            );
        }
    }

    #[test]
    fn messages_round_trip() {
        let s = farm::Scenario {
            scene_id: 3,
            target: 2,
            agnostic: Some(farm::AgnosticLabel {
                stable: false,
                max_corner_displacement_m: 0.02,
                peak_dv_mps: 0.3,
                effect: vec![3, 4],
                borderline: false,
                p_safe: None,
            }),
            split: farm::Split::Val as i32,
            ..Default::default()
        };
        let back = farm::Scenario::decode(s.encode_to_vec().as_slice()).unwrap();
        assert_eq!(s, back);
        let img = foxglove::RawImage {
            width: 2,
            height: 1,
            encoding: "mono8".into(),
            step: 2,
            data: vec![0, 1],
            ..Default::default()
        };
        assert_eq!(
            img,
            foxglove::RawImage::decode(img.encode_to_vec().as_slice()).unwrap()
        );
    }
}
