#!/usr/bin/env python3
"""Disagreement classes of a cross-checked label file (`farm label --cross-check N --out F`).

Usage: scripts/cross_check_classes.py LABELS.jsonl [--examples K] [--load-share-margin M]

Prints, per scene type and label kind, how many labels were compared and agreed (overall and
outside the borderline band, as `farm label` does), then the disagreements outside the band
grouped by (direction, friction, which engine says safe), with the scene/target of the first K
cases of each class, so a case can be re-run or rendered.  A file labelled with
`--friction-skew D` also gets the directional agreement over the triples whose verdict neither
engine's skewed runs flip, and its classes say "(skew flips)" where one did.  A file labelled
with the load-share rule (the default's, M = 0.15 unless told; `--load-share-margin M` when it
was labelled with another M) has each side of a triple in the band as
`LabelConfig::extraction_in_band` says (a label the rule made unsafe is judged by its share; the
referee records its own share since it runs the same rule), and its classes say "(by share)"
where the rule decided our side, "(referee by share)" where it decided the referee's.  Standard
library only.
"""
import collections
import json
import sys

# LabelConfig's defaults (plan/src/config/label.rs): borderline_ratio,
# deletion.displacement_threshold_m, deletion.velocity_threshold_mps, extraction.threshold_m.
# A file labelled with other values needs them here.
RATIO = 2.0
DEL_DISP, DEL_DV, EXT = 0.005, 0.08, 0.005


LOAD_SHARE_BAND = 0.05  # plan/src/config/label.rs


def in_band(o, margin):
    """`LabelConfig::extraction_in_band`: one side of a directional triple (ours or the
    referee's, which records the same magnitudes) in the band, and whether the load-share rule
    decided it."""
    share = o.get("load_share")
    if not margin or share is None:
        return band(o["max_displacement_m"], EXT), False
    cut = 0.5 - margin
    if o["max_displacement_m"] > EXT:
        return band(o["max_displacement_m"], EXT), False
    decided = share >= cut
    return abs(share - cut) < LOAD_SHARE_BAND or (not decided and band(o["max_displacement_m"], EXT)), decided


def band(v, thr):
    return thr / RATIO <= v <= thr * RATIO


def robust(safe, skewed):
    """Whether the friction-skew check (when it ran) keeps the verdict."""
    return skewed is None or all((m <= EXT) == safe for m in skewed)


def count(totals, kind, label, clear, agree, robust_both=True):
    totals[(kind, label, "robust")] += clear and robust_both
    totals[(kind, label, "robust_agreed")] += clear and robust_both and agree
    totals[(kind, label, "compared")] += 1
    totals[(kind, label, "agreed")] += agree
    totals[(kind, label, "clear")] += clear
    totals[(kind, label, "clear_agreed")] += clear and agree


def main():
    path = sys.argv[1]
    k = int(sys.argv[sys.argv.index("--examples") + 1]) if "--examples" in sys.argv else 3
    if "--load-share-margin" in sys.argv:
        margin = float(sys.argv[sys.argv.index("--load-share-margin") + 1])
    else:
        # The rule records a share on every sideways outcome; the default's margin is 0.15.
        with open(path) as f:
            margin = 0.15 if any('"load_share"' in line for line in f) else 0.0
        print(f"load-share margin {margin} (pass --load-share-margin M for another)")
    totals = collections.Counter()
    classes = collections.defaultdict(list)
    scenes = collections.Counter()
    for line in open(path):
        r = json.loads(line)
        c = r.get("cross_check")
        kind = r["key"]["kind"]
        scenes[(kind, c is not None)] += 1
        if not c:
            continue
        a = r["agnostic"]
        sev = max(a["max_corner_displacement_m"] / DEL_DISP, a["peak_dv_mps"] / DEL_DV)
        clear = not band(sev, 1.0) and not band(c["agnostic_max_displacement_m"] / DEL_DISP, 1.0)
        agree = c["agnostic_agrees"]
        count(totals, kind, "deletion", clear, agree)
        if clear and not agree:
            who = "ours stable" if a["stable"] else "referee stable"
            classes[(kind, "deletion", who)].append(
                (r["scene"], r["target"], a["max_corner_displacement_m"], c["agnostic_max_displacement_m"]))
        ours = {}
        for d in (r.get("skill") or {}).get("directions", []):
            for o in d["outcomes"]:
                ours[(d["direction"], o["friction"])] = o
        checked = {(x["direction"], x["friction"]) for x in c.get("directions", [])}
        for key in ours:
            if key not in checked:
                # The referee's untouched scene moves at this friction: not comparable.
                totals[(kind, "directions", "restless")] += 1
                classes[(kind, "directions", f"{key[1]} not comparable (scene moves at rest)")].append(
                    (r["scene"], r["target"], ours[key]["max_displacement_m"], float("nan")))
        for x in c.get("directions", []):
            o = ours.get((x["direction"], x["friction"]))
            if o is None:
                continue
            ours_band, by_share = in_band(o, margin)
            theirs_band, theirs_by_share = in_band(x, margin)
            clear = not ours_band and not theirs_band
            agree = x["agrees"]
            both = robust(o["safe"], o.get("skewed_displacement_m")) and robust(
                x["safe"], x.get("skewed_displacement_m"))
            count(totals, kind, "directions", clear, agree, both)
            if clear and not both:
                totals[(kind, "directions", "skew_flipped")] += 1
            if clear and not agree:
                who = "ours safe" if o["safe"] else "referee safe"
                who += "" if both else " (skew flips)"
                who += " (by share)" if by_share else ""
                who += " (referee by share)" if theirs_by_share else ""
                classes[(kind, "directions", f'{x["direction"]} {x["friction"]} {who}')].append(
                    (r["scene"], r["target"], o["max_displacement_m"], x["max_displacement_m"]))
    for kind in sorted({t[0] for t in totals}):
        for label in ("deletion", "directions"):
            n = totals[(kind, label, "compared")]
            if not n:
                continue
            cl = totals[(kind, label, "clear")]
            extra = f"  not comparable {totals[(kind, label, 'restless')]}" if label == "directions" else ""
            if totals[(kind, label, "skew_flipped")]:
                r = totals[(kind, label, "robust")]
                extra += (f"  skew-robust in both {r:5}  agree {100 * totals[(kind, label, 'robust_agreed')] / max(r, 1):5.1f} %"
                          f"  (flipped {totals[(kind, label, 'skew_flipped')]})")
            print(f"{kind:8} {label:10} compared {n:5}  agree {100 * totals[(kind, label, 'agreed')] / n:5.1f} %"
                  f"  outside band {cl:5}  agree {100 * totals[(kind, label, 'clear_agreed')] / max(cl, 1):5.1f} %{extra}")
    for kind in sorted({k for k, _ in scenes}):
        print(f"{kind:8} scenarios with a referee verdict {scenes[(kind, True)]}, without (scene not reproduced or not sampled) {scenes[(kind, False)]}")
    print("\ndisagreements outside the band (scene, target, ours mm, referee mm):")
    for key, cases in sorted(classes.items(), key=lambda kv: -len(kv[1])):
        ex = ", ".join(f"{s}/{t} {o * 1e3:.1f}/{m * 1e3:.1f}" for s, t, o, m in cases[:k])
        print(f"  {' '.join(key):40} {len(cases):4}   {ex}")


if __name__ == "__main__":
    main()
