#!/usr/bin/env python3
"""Which labels moved between two `farm label` outputs of the same scenes (JSON Lines), and how
far each moved label's first run was from its threshold.

    python3 scripts/label_diff.py BEFORE.jsonl AFTER.jsonl [--deletion-threshold-m 0.005
        --velocity-threshold-mps 0.08 --extraction-threshold-m 0.005]

Scenarios are matched by (scene key, target); a scene labelled in one file and rejected in the
other is counted, not compared. Distances are the BEFORE run's magnitude over its threshold:
1.0 is on the threshold, 2.0 twice it (outside the default borderline band), 0.5 half.
Exits 1 when the files share no scenario.
"""
import argparse
import json
import sys


def records(path):
    out = {}
    with open(path, encoding="utf-8") as f:
        for n, line in enumerate(f, 1):
            line = line.strip()
            if not line:
                continue
            try:
                r = json.loads(line)
            except json.JSONDecodeError as e:
                sys.exit(f"{path}:{n}: not JSON: {e}")
            key = r.get("key") or {}
            ident = (key.get("kind"), key.get("param"), key.get("ordinal"), r.get("target"))
            out[ident] = r
    return out


def pulls(r):
    skill = r.get("skill") or {}
    for d in skill.get("directions", []):
        for o in d.get("outcomes", []):
            yield (d.get("direction"), o.get("friction")), o


def band(ratio):
    for lo, hi, name in [(0, 0.5, "< 0.5×"), (0.5, 0.8, "0.5–0.8×"), (0.8, 1.25, "0.8–1.25×"),
                         (1.25, 2.0, "1.25–2×"), (2.0, float("inf"), "≥ 2×")]:
        if lo <= ratio < hi:
            return name
    return "?"


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("before")
    ap.add_argument("after")
    ap.add_argument("--deletion-threshold-m", type=float, default=0.005)
    ap.add_argument("--velocity-threshold-mps", type=float, default=0.08)
    ap.add_argument("--extraction-threshold-m", type=float, default=0.005)
    a = ap.parse_args()
    before, after = records(a.before), records(a.after)
    shared = sorted(set(before) & set(after), key=str)
    if not shared:
        sys.exit("the two files share no scenario")
    only = len(set(before) ^ set(after))
    deletions = moved_del = effect_changed = 0
    n_pulls = moved_pulls = 0
    del_bands, pull_bands, by_dir = {}, {}, {}
    for k in shared:
        x, y = before[k], after[k]
        ax, ay = x["agnostic"], y["agnostic"]
        deletions += 1
        if sorted(ax.get("effect", [])) != sorted(ay.get("effect", [])):
            effect_changed += 1
        if ax["stable"] != ay["stable"]:
            moved_del += 1
            r = max(ax["max_corner_displacement_m"] / a.deletion_threshold_m,
                    ax["peak_dv_mps"] / a.velocity_threshold_mps)
            del_bands[band(r)] = del_bands.get(band(r), 0) + 1
        py = dict(pulls(y))
        for ident, o in pulls(x):
            q = py.get(ident)
            if q is None:
                continue
            n_pulls += 1
            if o["safe"] != q["safe"]:
                moved_pulls += 1
                r = o["max_displacement_m"] / a.extraction_threshold_m
                pull_bands[band(r)] = pull_bands.get(band(r), 0) + 1
                way = "safe→unsafe" if o["safe"] else "unsafe→safe"
                by_dir[way] = by_dir.get(way, 0) + 1
    print(f"scenarios compared: {len(shared)} (in one file only: {only})")
    print(f"deletion verdicts moved: {moved_del} of {deletions}; effect masks changed: "
          f"{effect_changed}; before-run severity over threshold: {del_bands}")
    print(f"directional verdicts moved: {moved_pulls} of {n_pulls} ({by_dir}); before-run "
          f"displacement over threshold: {pull_bands}")


if __name__ == "__main__":
    main()
