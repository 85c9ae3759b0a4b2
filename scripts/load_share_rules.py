#!/usr/bin/env python3
"""What rules on the held target's load share would do to the Jenga directional labels and to
their agreement with the referee: the measurement behind docs/physics.md "Rules on the load
share". Standard library only.

Usage: scripts/load_share_rules.py LABELS.jsonl SHARES.txt

LABELS.jsonl: `farm label --cross-check N --extraction kinematic --out` of a thesis-preset cut;
SHARES.txt: `cargo run -p farm-worker --example load_share -- SEED JENGA CLUTTER` of the same
cut, fed every Jenga (scene/target/direction/friction) of LABELS.jsonl. Two rules, each at
margins m, on sideways pulls only (UP lifts what rests on the target whatever its share):

- flag: a label whose share lies within m of 1/2 is borderline (left out of "outside the band");
- conservative: a safe label whose share is at least 1/2 - m becomes unsafe (it is safe only if
  it stays safe when the target carries up to m more of the load).
"""
import collections
import json
import re
import sys

EXT, RATIO = 0.005, 2.0


def band(v):
    return EXT / RATIO <= v <= EXT * RATIO


def shares(path):
    out = {}
    for line in open(path):
        case, rest = line.split(": ", 1)
        m = re.match(r"([\d.]+)", rest)
        out[case] = float(m.group(1)) if m else None
    return out


def run(recs, sh, rule, m):
    """(triples outside the band, agreed, disagreement classes, safe fraction per direction)."""
    clear = agreed = 0
    classes = collections.Counter()
    safe, n = collections.Counter(), collections.Counter()
    flagged = sideways = 0
    for r in recs:
        ours = {}
        for d in r["skill"]["directions"]:
            for o in d["outcomes"]:
                s = sh.get(f'{r["scene"]}/{r["target"]}/{d["direction"]}/{o["friction"]}')
                side = d["direction"] != "UP" and s is not None
                flag = rule == "flag" and side and abs(s - 0.5) < m
                flip = rule == "conservative" and side and o["safe"] and s >= 0.5 - m
                ours[(d["direction"], o["friction"])] = (o, o["safe"] and not flip, flag, flip)
                safe[d["direction"]] += o["safe"] and not flip
                n[d["direction"]] += 1
                if d["direction"] != "UP":
                    sideways += 1
                    flagged += flag or flip
        for x in (r.get("cross_check") or {}).get("directions", []):
            o, ours_safe, flag, flip = ours[(x["direction"], x["friction"])]
            # A relabelled triple is decided by the share, not by its displacement.
            if band(x["max_displacement_m"]) or flag or (not flip and band(o["max_displacement_m"])):
                continue
            clear += 1
            if ours_safe == x["safe"]:
                agreed += 1
            else:
                classes["ours safe" if ours_safe else "referee safe"] += 1
    return clear, agreed, classes, {d: safe[d] / max(1, n[d]) for d in n}, flagged / max(1, sideways)


def main():
    recs = [r for r in map(json.loads, open(sys.argv[1])) if r["key"]["kind"] == "jenga" and r.get("skill")]
    sh = shares(sys.argv[2])
    print("rule          m     outside  agree    ours safe / referee safe   sideways touched   safe UP FW BK LF RT")
    for rule, margins in (("none", [0.0]), ("flag", [0.1, 0.15, 0.2, 0.25]),
                          ("conservative", [0.05, 0.1, 0.15, 0.2, 0.25])):
        for m in margins:
            clear, agreed, cls, safe, touched = run(recs, sh, rule, m)
            print(f"{rule:12s} {m:5.2f}  {clear:7d}  {100 * agreed / max(1, clear):5.1f} %  "
                  f"{cls['ours safe']:9d} / {cls['referee safe']:<12d}  {100 * touched:10.1f} %     " +
                  " ".join(f"{100 * safe[d]:3.0f}" for d in ("UP", "FW", "BK", "LF", "RT")))


if __name__ == "__main__":
    main()
