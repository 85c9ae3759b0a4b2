#!/usr/bin/env python3
"""What rules on the held target's load share would do to the Jenga directional labels and to
their agreement with the other engines: the measurement behind docs/physics.md "Rules on the
load share". Standard library only.

Usage: scripts/load_share_rules.py LABELS.jsonl SHARES.txt [--bullet ROWS.txt]

LABELS.jsonl: `farm label --cross-check N --extraction kinematic --out` of a thesis-preset cut
(the rule off); SHARES.txt: `cargo run -p farm-lab --example load_share -- SEED JENGA CLUTTER`
of the same cut, fed every Jenga scene/target/direction/friction of LABELS.jsonl; ROWS.txt:
`scripts/bullet_tiebreak.py SCENES LABELS --population K --rows --shares` of the same cut. Rules,
on sideways pulls only (UP lifts what rests on the target whatever its share), at margins m:

- flag: a label whose share lies within m of 1/2 is borderline (left out of "outside the band");
- rule: `--load-share-margin m` as the labeller applies it (LabelConfig::extraction_in_band):
  a safe label whose share is at least 1/2 - m becomes unsafe, and a share within
  LOAD_SHARE_BAND of that cut is borderline; "rule, no share band" leaves the band out.

For each it prints agreement with the MuJoCo referee outside the band (and, with --bullet, with
Bullet on the random triples), the share of sideways triples it touches (flags or relabels) and
the safe fraction per direction.
"""
import collections
import json
import re
import sys

EXT, RATIO = 0.005, 2.0
LOAD_SHARE_BAND = 0.05  # plan/src/config/label.rs


def band(v):
    return EXT / RATIO <= v <= EXT * RATIO


def shares(path):
    out = {}
    for line in open(path):
        case, rest = line.split(": ", 1)
        m = re.match(r"([\d.]+)", rest)
        out[case] = float(m.group(1)) if m else 0.0
    return out


def judge(rule, m, direction, disp, share):
    """(safe, in band, touched) of our side of one triple under a rule."""
    safe = disp <= EXT
    if direction == "UP" or rule == "none":
        return safe, band(disp), False
    if rule == "flag":
        near = abs(share - 0.5) < m
        return safe, band(disp) or near, near
    cut = 0.5 - m
    if not safe:
        return False, band(disp), False
    decided = share >= cut
    near = rule == "rule" and abs(share - cut) < LOAD_SHARE_BAND
    return not decided, near or (not decided and band(disp)), decided


RULES = [("none", 0.0)] + [("flag", m) for m in (0.1, 0.2, 0.25)] + [
    (r, m) for r in ("rule", "rule, no share band") for m in (0.1, 0.15, 0.2, 0.25)]


def main():
    recs = [r for r in map(json.loads, open(sys.argv[1])) if r["key"]["kind"] == "jenga" and r.get("skill")]
    sh = shares(sys.argv[2])
    bullet = []
    if "--bullet" in sys.argv:
        pat = re.compile(r"\s*scene (\d+) target (\d+) (\w+) (\w+): rapier ([\d.]+) mm, bullet ([\d.]+) mm")
        for line in open(sys.argv[sys.argv.index("--bullet") + 1]):
            g = pat.match(line)
            if g:
                s, t, d, f, ours, b = g.groups()
                bullet.append((f"{s}/{t}/{d}/{f}", d, float(ours) / 1e3, float(b) / 1e3))
    print("rule                   m   | MuJoCo: outside agree  (ours safe / its safe) | Bullet: outside agree"
          "  | sideways touched | safe UP FW BK LF RT")
    for rule, m in RULES:
        clear = agreed = 0
        cls = collections.Counter()
        safe, n = collections.Counter(), collections.Counter()
        touched = sideways = 0
        for r in recs:
            ours = {}
            for d in r["skill"]["directions"]:
                for o in d["outcomes"]:
                    s = sh.get(f'{r["scene"]}/{r["target"]}/{d["direction"]}/{o["friction"]}', 0.0)
                    v = judge(rule, m, d["direction"], o["max_displacement_m"], s)
                    ours[(d["direction"], o["friction"])] = v
                    safe[d["direction"]] += v[0]
                    n[d["direction"]] += 1
                    if d["direction"] != "UP":
                        sideways += 1
                        touched += v[2]
            for x in (r.get("cross_check") or {}).get("directions", []):
                ok, in_band, _ = ours[(x["direction"], x["friction"])]
                if in_band or band(x["max_displacement_m"]):
                    continue
                clear += 1
                agreed += ok == x["safe"]
                cls["ours safe" if ok and not x["safe"] else "its safe" if x["safe"] and not ok else "="] += 1
        b_clear = b_agreed = 0
        for case, d, disp, b in bullet:
            ok, in_band, _ = judge(rule, m, d, disp, sh.get(case, 0.0))
            if in_band or band(b):
                continue
            b_clear += 1
            b_agreed += ok == (b <= EXT)
        bcell = f"{b_clear:4d}  {100 * b_agreed / max(1, b_clear):5.1f} %" if bullet else "    -"
        print(f"{rule:20s} {m:4.2f}  | {clear:12d}  {100 * agreed / max(1, clear):5.1f} %  "
              f"({cls['ours safe']:4d} / {cls['its safe']:<4d})        | {bcell:>20s} | {100 * touched / max(1, sideways):13.1f} %  | "
              + " ".join(f"{100 * safe[d] / max(1, n[d]):3.0f}" for d in ("UP", "FW", "BK", "LF", "RT")))


if __name__ == "__main__":
    main()
