"""Dev analysis (README.md "Generator 12"): the load-share rule re-judged offline with a gate on
how far the pull drags a resting block, against the engines' consensus. For each sideways triple
the rule decides (nothing moved over 5 mm in Rapier, a share at or over the cut), the blocks
resting on the target (centre above, bottom within 3 mm of its top, footprints overlapping) and,
for each, the travel: how far the target moves along the pull before its footprint leaves the
block's (capped at the pull's 0.2 m). A gate keeps the rule's verdict only where
mu x share x travel reaches K (the friction work on the resting block over its own weight).
Run where dev.jsonl, scenes.jsonl and bullet{0,1}.jsonl are; not part of the product."""
import collections
import json
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "..", "scripts"))
import label_check as lc

CUT = 0.2
DIST = 0.2
MU = {"low": 0.2, "medium": 0.5, "high": 0.8}
UNIT = {"FW": (0, 1), "BK": (0, -1), "LF": (-1, 0), "RT": (1, 0)}


def rot(q):
    w, x, y, z = q
    return [[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]]


def corners(b):
    r = rot(b["quaternion"])
    h = [s / 2 for s in b["size"]]
    out = []
    for sx in (-1, 1):
        for sy in (-1, 1):
            for sz in (-1, 1):
                l = (sx * h[0], sy * h[1], sz * h[2])
                out.append([b["position"][i] + sum(r[i][j] * l[j] for j in range(3)) for i in range(3)])
    return out


def span(cs, u):
    p = [c[0] * u[0] + c[1] * u[1] for c in cs]
    return min(p), max(p)


def resting(blocks, t):
    ct = corners(blocks[t])
    top = max(c[2] for c in ct)
    out = []
    for j, b in enumerate(blocks):
        if j == t or b["position"][2] <= blocks[t]["position"][2]:
            continue
        cj = corners(b)
        if abs(min(c[2] for c in cj) - top) > 0.003:
            continue
        if all(span(cj, u)[0] < span(ct, u)[1] and span(ct, u)[0] < span(cj, u)[1]
               for u in ((1, 0), (0, 1))):
            out.append(cj)
    return ct, out


def travel(blocks, t, d):
    ct, rs = resting(blocks, t)
    u = UNIT[d]
    t0 = span(ct, u)[0]
    return max([min(DIST, max(0.0, span(cj, u)[1] - t0)) for cj in rs], default=0.0)


def main():
    recs = lc.load("dev.jsonl")
    labels = lc.triples(recs)
    mj, _ = lc.referee(recs)
    bl = lc.bullet(["bullet0.jsonl", "bullet1.jsonl"])
    agreed, split = lc.consensus(mj, bl)
    scenes = {s["id"]: s for s in map(json.loads, open("scenes.jsonl"))}
    rows = []
    for k in set(mj) & set(bl):
        if k[2] == "UP" or k not in labels:
            continue
        safe, disp, p, share = labels[k]
        judged = share is not None and disp <= lc.EXT and share > 0
        tr = travel(scenes[k[0]]["blocks"], k[1], k[2]) if judged else None
        rows.append((k, safe, disp, share, tr))
    def score(gate):
        n = a = 0
        for k, safe, disp, share, tr in rows:
            if k not in agreed:
                continue
            v = safe
            if tr is not None:
                v = not gate(k, share, tr)
            n += 1
            a += v == agreed[k]
        return a, n
    print("nominal (share >= cut):", score(lambda k, s, tr: s >= CUT))
    for L in (0.03, 0.04, 0.05, 0.06):
        print("share >= cut, travel >= %.2f:" % L, score(lambda k, s, tr, L=L: s >= CUT and tr >= L))
    for K in (0.001, 0.0015, 0.002, 0.0025, 0.003, 0.004, 0.005):
        print("share >= cut, mu*share*travel >= %.4f:" % K,
              score(lambda k, s, tr, K=K: s >= CUT and MU[k[3]] * s * tr >= K))
    for K in (0.001, 0.0015, 0.002, 0.0025, 0.003, 0.004, 0.005, 0.006):
        print("mu*share*travel >= %.4f alone:" % K, score(lambda k, s, tr, K=K: MU[k[3]] * s * tr >= K))
    tab = collections.Counter()
    for k, safe, disp, share, tr in rows:
        if tr is None or share < CUT:
            continue
        c = "safe" if k in agreed and agreed[k] else ("unsafe" if k in agreed else "split")
        tab[(round(tr * 1000 / 5) * 5, k[3], c)] += 1
    print("rule-decided triples by travel (mm, 5 mm bins) and friction: both safe / both unsafe / split")
    for tr in sorted({t[0] for t in tab}):
        print(tr, " ".join("%s %d/%d/%d" % (f, tab[(tr, f, "safe")], tab[(tr, f, "unsafe")], tab[(tr, f, "split")])
                           for f in lc.FRICTIONS))


if __name__ == "__main__":
    main()
