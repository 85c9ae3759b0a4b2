#!/usr/bin/env python3
"""Labels against engines that judge as the thesis defines the label, by displacement: the
MuJoCo referee's records and Bullet's (`bullet_tiebreak.py --judge`). For each candidate label
set: directional agreement over every judged Jenga triple with a Wilson 95 % interval (sideways
and UP apart), the agreements both engines call unsafe while one saw nothing move (the
load-share rule's verdicts), deletion agreement with the referee, the triples the referee could
not judge per friction; for labels with `p_safe`, the Brier score and expected calibration error
against each engine's outcome, and a reliability diagram. With both engines, also the engines'
agreement with each other and each candidate against their consensus (the triples both judge
and agree on): agreement, which way the misses go, `p_safe`'s Brier score and calibration error
with a split counted as 0.5, and how often `p_safe` is inside (0.1, 0.9) where they split and
outside where they agree (`--rows` lists the misses). Behind docs/labels.md "Checked against
displacement" and docs/checks/.

Usage: scripts/label_check.py --referee REF.jsonl [--bullet B.jsonl ...] [--candidate NAME=LABELS.jsonl ...]
                              [--json OUT.json] [--png OUT.png] [--rows]

REF.jsonl is `farm label --cross-check N` output (its `cross_check` records are the MuJoCo
outcomes; its own labels are the candidate "default"). A candidate file with its own
`cross_check` records (another extraction model, whose referee ran that model) is judged against
those. The PNG needs matplotlib; the rest only the standard library.
"""
import collections
import json
import math
import sys

EXT = 0.005  # the extraction threshold (m), LabelConfig::extraction.threshold_m
BINS = 10    # equal-width bins of the calibration error, as trainer::metrics::ECE_BINS
FRICTIONS = ("low", "medium", "high")


def wilson(k, n, z=1.96):
    if n == 0:
        return (0.0, 1.0)
    p = k / n
    den = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return (max(0.0, centre - half), min(1.0, centre + half))


def load(path):
    return [json.loads(line) for line in open(path)]


def triples(records):
    """(scene, target, direction, friction) -> (safe, displacement m, p_safe or None, load share
    or None) of every Jenga directional outcome."""
    out = {}
    for r in records:
        if r["key"]["kind"] != "jenga":
            continue
        for d in (r.get("skill") or {}).get("directions", []):
            for o in d["outcomes"]:
                out[(r["scene"], r["target"], d["direction"], o["friction"])] = (
                    o["safe"], o["max_displacement_m"], o.get("p_safe"), o.get("load_share"))
    return out


def referee(records):
    """The referee's displacement verdicts: key -> safe; and its deletions: (scene, target) ->
    (its stable, ours)."""
    dirs, dels = {}, {}
    for r in records:
        if r["key"]["kind"] != "jenga":
            continue
        c = r.get("cross_check")
        if c is not None:
            dels[(r["scene"], r["target"])] = (c["agnostic_stable"], r["agnostic"]["stable"])
            for o in c.get("directions", []):
                dirs[(r["scene"], r["target"], o["direction"], o["friction"])] = (
                    o["max_displacement_m"] <= EXT)
    return dirs, dels


def bullet(paths):
    out = {}
    for p in paths:
        for r in load(p):
            if r["bullet_m"] is not None:
                out[(r["scene"], r["target"], r["direction"], r["friction"])] = r["bullet_m"] <= EXT
    return out


def agreement(labels, engine, verdict):
    """Agreement of `verdict(label)` with the engine over every triple both have."""
    n = k = unmoved = 0
    by_side = collections.Counter()
    for key, safe in engine.items():
        if key not in labels:
            continue
        v = verdict(labels[key])
        if v is None:
            continue
        side = "UP" if key[2] == "UP" else "sideways"
        n += 1
        k += v == safe
        by_side[(side, "n")] += 1
        by_side[(side, "k")] += v == safe
        # Both unsafe though the label's own displacement stayed under the threshold: its
        # verdict is the rule's.
        unmoved += (v == safe and not v and labels[key][1] <= EXT)
    lo, hi = wilson(k, n)
    res = {"judged": n, "agree": k, "rate": k / n if n else None, "wilson95": [lo, hi],
           "agreed_unsafe_unmoved": unmoved}
    for side in ("sideways", "UP"):
        sn, sk = by_side[(side, "n")], by_side[(side, "k")]
        res[side] = {"judged": sn, "agree": sk, "rate": sk / sn if sn else None,
                     "wilson95": list(wilson(sk, sn))}
    return res


def consensus(mj, bl):
    """The triples both engines judged: key -> safe where they agree, and the keys where they
    split."""
    both = [k for k in mj if k in bl]
    agreed = {k: mj[k] for k in both if mj[k] == bl[k]}
    split = [k for k in both if mj[k] != bl[k]]
    return agreed, split


def against_consensus(labels, agreed, split):
    """Agreement with the engines' consensus, which way the misses go, and how `p_safe` sits
    where the engines agree and where they split."""
    keys = [k for k in agreed if k in labels]
    res = agreement(labels, agreed, lambda t: t[0])
    res["both_safe_called_unsafe"] = sum(1 for k in keys if agreed[k] and not labels[k][0])
    res["both_unsafe_called_safe"] = sum(1 for k in keys if not agreed[k] and labels[k][0])
    misses = [k for k in keys if agreed[k] and not labels[k][0]]
    # A miss the labeller saw nothing move in is the load-share rule's alone.
    res["both_safe_rule_alone"] = sum(1 for k in misses if labels[k][1] <= EXT)
    ps_agreed = [labels[k][2] for k in keys if labels[k][2] is not None]
    ps_split = [labels[k][2] for k in split if k in labels and labels[k][2] is not None]
    if ps_agreed or ps_split:
        inside = lambda p: 0.1 < p < 0.9
        res["p_safe_inside_where_split"] = [sum(map(inside, ps_split)), len(ps_split)]
        res["p_safe_outside_where_agreed"] = [sum(not inside(p) for p in ps_agreed), len(ps_agreed)]
        # A split counts as 0.5 (fixed before the pre-registered run, issue 47 item 3).
        target = dict(agreed)
        target.update({k: 0.5 for k in split})
        res["p_safe"] = calibration(labels, target)
        res["p_safe_agreed_only"] = calibration(labels, agreed)
        res["hard_label_brier"] = hard_brier(labels, target)
    return res


def hard_brier(labels, engine):
    pairs = [(float(labels[k][0]), float(v)) for k, v in engine.items() if k in labels]
    return sum((p - y) ** 2 for p, y in pairs) / len(pairs) if pairs else None


def calibration(labels, engine):
    """Brier score and expected calibration error of p_safe against the engine's outcomes,
    and the reliability bins."""
    pairs = [(labels[key][2], float(safe)) for key, safe in engine.items()
             if key in labels and labels[key][2] is not None]
    if not pairs:
        return None
    brier = sum((p - y) ** 2 for p, y in pairs) / len(pairs)
    bins = [[0, 0.0, 0.0] for _ in range(BINS)]
    for p, y in pairs:
        b = bins[min(int(p * BINS), BINS - 1)]
        b[0] += 1
        b[1] += p
        b[2] += y
    ece = sum(abs(s / n - o / n) * n for n, s, o in bins if n) / len(pairs)
    return {"n": len(pairs), "brier": brier, "ece": ece,
            "bins": [{"n": n, "mean_p": s / n, "observed": o / n} for n, s, o in bins if n]}


def main():
    argv = sys.argv[1:]

    def many(flag):
        return [argv[i + 1] for i, a in enumerate(argv) if a == flag]

    def one(flag):
        v = many(flag)
        return v[0] if v else None

    ref_records = load(one("--referee"))
    mj, dels = referee(ref_records)
    bl = bullet(many("--bullet"))
    cands = [("default", ref_records)] + [
        (c.split("=", 1)[0], load(c.split("=", 1)[1])) for c in many("--candidate")]
    report = {"referee_triples": len(mj), "bullet_triples": len(bl), "candidates": {}}
    if bl:
        both = [k for k in mj if k in bl]
        ek = sum(1 for k in both if mj[k] == bl[k])
        report["engines_agree"] = {"judged": len(both), "agree": ek,
                                   "rate": ek / len(both) if both else None,
                                   "wilson95": list(wilson(ek, len(both)))}
    # The referee's unjudged triples per friction, over its cross-checked scenes' triples.
    meant = collections.Counter()
    unjudged = collections.Counter()
    for key in triples(ref_records):
        meant[key[3]] += 1
        unjudged[key[3]] += key not in mj
    report["referee_unjudged"] = {f: [unjudged[f], meant[f]] for f in FRICTIONS}
    dk = sum(1 for a, b in dels.values() if a == b)
    report["deletion"] = {"judged": len(dels), "agree": dk,
                          "rate": dk / len(dels) if dels else None,
                          "wilson95": list(wilson(dk, len(dels)))}
    for name, records in cands:
        labels = triples(records)
        own_mj, _ = referee(records)
        engine_mj = own_mj if own_mj and name != "default" else mj
        c = {"mujoco": agreement(labels, engine_mj, lambda t: t[0]),
             "bullet": agreement(labels, bl, lambda t: t[0]) if bl and not (own_mj and name != "default") else None}
        if any(t[2] is not None for t in labels.values()):
            major = lambda t: None if t[2] is None else t[2] >= 0.5
            c["ensemble_majority"] = {"mujoco": agreement(labels, engine_mj, major),
                                      "bullet": agreement(labels, bl, major) if bl else None}
            c["p_safe"] = {"mujoco": calibration(labels, engine_mj),
                           "bullet": calibration(labels, bl) if bl else None}
        if bl and mj:
            agreed, split = consensus(engine_mj, bl)
            c["consensus"] = against_consensus(labels, agreed, split)
            if "--rows" in argv:
                for k in sorted(agreed):
                    if k in labels and labels[k][0] != agreed[k]:
                        t = labels[k]
                        print(f"miss {name}: {k} engines {'safe' if agreed[k] else 'unsafe'}; "
                              f"ours {t[1] * 1e3:.1f} mm, share {t[3]}, p_safe {t[2]}")
        report["candidates"][name] = c
    out = one("--json")
    if out:
        json.dump(report, open(out, "w"), indent=1)
    print_report(report)
    png = one("--png")
    if png:
        plot(report, png)


def fmt(a):
    if not a or not a["judged"]:
        return "-"
    lo, hi = a["wilson95"]
    return f"{100 * a['rate']:.1f} % of {a['judged']} [{100 * lo:.1f}, {100 * hi:.1f}]"


def print_report(r):
    u = r["referee_unjudged"]
    print("referee: no verdict " + " / ".join(
        f"{f} {100 * u[f][0] / max(1, u[f][1]):.1f} % of {u[f][1]}" for f in FRICTIONS))
    print(f"deletions against the referee: {fmt(r['deletion'])}")
    if "engines_agree" in r:
        print(f"MuJoCo and Bullet agree: {fmt(r['engines_agree'])}")
    for name, c in r["candidates"].items():
        for engine in ("mujoco", "bullet"):
            a = c.get(engine)
            if not a:
                continue
            print(f"{name:>18} vs {engine:6}: all {fmt(a)}; sideways {fmt(a['sideways'])}; "
                  f"UP {fmt(a['UP'])}; {a['agreed_unsafe_unmoved']} agreed unsafe, nothing moved")
        k = c.get("consensus")
        if k:
            print(f"{name:>18} vs consensus: {fmt(k)}; both safe, called unsafe "
                  f"{k['both_safe_called_unsafe']} ({k['both_safe_rule_alone']} the rule alone); "
                  f"both unsafe, called safe {k['both_unsafe_called_safe']}")
            if "p_safe" in k and k["p_safe"]:
                i, n = k["p_safe_inside_where_split"]
                o, m = k["p_safe_outside_where_agreed"]
                print(f"{name + ' p_safe':>18} vs consensus: Brier {k['p_safe']['brier']:.3f}, "
                      f"ECE {k['p_safe']['ece']:.3f} (hard label's Brier {k['hard_label_brier']:.3f}); "
                      f"in (0.1, 0.9) where split {i}/{n}, outside where agreed {o}/{m}")
        if "p_safe" in c:
            for engine in ("mujoco", "bullet"):
                a = c["ensemble_majority"].get(engine)
                p = c["p_safe"].get(engine)
                if a:
                    print(f"{name + ' p>=0.5':>18} vs {engine:6}: all {fmt(a)}; sideways {fmt(a['sideways'])}")
                if p:
                    print(f"{name + ' p_safe':>18} vs {engine:6}: Brier {p['brier']:.3f}, ECE {p['ece']:.3f} (n {p['n']})")


def plot(r, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(4.5, 4.5), dpi=120)
    ax.plot([0, 1], [0, 1], color="0.7", lw=1, label="calibrated")
    for (engine, colour) in (("mujoco", "tab:blue"), ("bullet", "tab:orange")):
        p = r["candidates"]["default"].get("p_safe", {}).get(engine)
        if not p:
            continue
        xs = [b["mean_p"] for b in p["bins"]]
        ys = [b["observed"] for b in p["bins"]]
        ax.plot(xs, ys, "o-", color=colour,
                label=f"{engine}: Brier {p['brier']:.3f}, ECE {p['ece']:.3f}, n {p['n']}")
        for b in p["bins"]:
            ax.annotate(str(b["n"]), (b["mean_p"], b["observed"]), fontsize=6,
                        xytext=(3, -8), textcoords="offset points", color=colour)
    ax.set_xlabel("p_safe (bin mean)")
    ax.set_ylabel("fraction safe by displacement in the engine")
    ax.set_title("P(safe) reliability, Jenga directions")
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    fig.savefig(path)


if __name__ == "__main__":
    main()
