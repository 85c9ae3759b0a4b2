"""Decodes a farm shard with the standard MCAP tools only (mcap + mcap-protobuf-support) and
prints what it found as JSON: the interop check that no code of ours is needed to read a shard."""
import json
import sys

from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory


def main(path):
    out = {"scenarios": [], "images": {}, "scene_updates": 0, "metadata": {}, "schemas": set()}
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for m in reader.iter_metadata():
            out["metadata"][m.name] = dict(m.metadata)
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            out["schemas"].add(schema.name)
            if channel.topic == "/scenario":
                out["scenarios"].append({
                    "log_time": message.log_time,
                    "scene_id": decoded.scene_id,
                    "target": decoded.target,
                    "stable": decoded.agnostic.stable,
                    "max_corner_displacement_m": decoded.agnostic.max_corner_displacement_m,
                    "effect": list(decoded.agnostic.effect),
                    "blocks": len(decoded.blocks),
                    "cameras": len(decoded.cameras),
                    "split": decoded.split,
                })
            elif channel.topic.startswith("/cam"):
                key = channel.topic
                img = out["images"].setdefault(key, {"count": 0})
                img["count"] += 1
                img["encoding"] = decoded.encoding
                img["width"] = decoded.width
                img["height"] = decoded.height
                img["bytes"] = len(decoded.data)
            elif channel.topic == "/blocks":
                out["scene_updates"] += 1
    out["schemas"] = sorted(out["schemas"])
    json.dump(out, sys.stdout)


if __name__ == "__main__":
    main(sys.argv[1])
