#!/usr/bin/env python3
"""A third engine on the Rapier/MuJoCo disagreements: Bullet (pybullet) re-runs the kinematic
extraction of cross-checked Jenga triples and says which engine it sides with.

Usage: scripts/bullet_tiebreak.py SCENES.jsonl LABELS.jsonl [--agreements K] [--seed S] [--rows [--shares]]
       scripts/bullet_tiebreak.py SCENES.jsonl LABELS.jsonl --population K [--seed S] [--rows [--shares]]
       scripts/bullet_tiebreak.py SCENES.jsonl LABELS.jsonl --judge OUT.jsonl [--sideways] [--sample K] [--seed S] [--part I/N]

SCENES.jsonl: the settled scenes (`cargo run -p farm-lab --example settled_scenes -- OUT SEED
JENGA CLUTTER`, the same cut as the labels); LABELS.jsonl: `farm label --cross-check N
--extraction kinematic --out` of that cut. Every Jenga direction triple outside the borderline
band on which the engines disagree is re-run, and K (default 200) random triples on which they
agree, as a control; `--rows` prints every case, and `--shares` adds to each the held target's
share of the load resting on it in Bullet (`World.share`). With `--population K` it instead compares
Rapier and Bullet alone on K random Jenga direction triples, the referee's verdict or not. Needs `pip install pybullet` (not part of the farm; a measurement tool,
docs/physics.md "A third engine on the disagreements").

Bullet is set up as the referee is: the settled poses on a fixed table; it rests 0.5 s and a
scene whose corners move more than 5 mm is not comparable; per friction a null experiment (2 s
untouched, > 2.5 mm: no verdict); the target an infinite-mass body (mass and inertia x 1e6, its
weight cancelled) whose pose and velocity are overwritten before every step along
s(t) = a t^2 / 2 (0.1 m/s^2, 0.2 m, 2 s); the verdict is the largest corner displacement of any
other block, safe at <= 5 mm. Bullet multiplies the two bodies' frictions, so each body gets
sqrt(mu); damping and sleeping are off; 1 ms steps with 100 solver iterations.
"""
import collections
import json
import math
import random
import sys

import pybullet as pb

EXT, RATIO = 0.005, 2.0
DT, ITER = 1e-3, 100
ACCEL, DIST = 0.1, 0.2
SETTLE_S, REST_TOL, DRIFT_TOL = 0.5, EXT / 2, 0.005
DENSITY, G, HEAVY = 500.0, 9.81, 1e6
SIDES = ("with rapier", "with mujoco", "with both", "against both", "band", "moves at rest",
         "scene not reproduced")
UNIT = {"UP": (0, 0, 1), "FW": (0, 1, 0), "BK": (0, -1, 0), "LF": (-1, 0, 0), "RT": (1, 0, 0)}


def band(v):
    return EXT / RATIO <= v <= EXT * RATIO


class World:
    """One scene in Bullet, settled once and restored before every experiment."""

    def __init__(self, scene):
        self.c = pb.connect(pb.DIRECT)
        pb.setGravity(0, 0, -G, physicsClientId=self.c)
        pb.setPhysicsEngineParameter(fixedTimeStep=DT, numSolverIterations=ITER, physicsClientId=self.c)
        table = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=[1, 1, 0.05], physicsClientId=self.c)
        self.table = pb.createMultiBody(0, table, basePosition=[0, 0, -0.05], physicsClientId=self.c)
        self.ids, self.half, self.mass = [], [], []
        for b in scene["blocks"]:
            h = [s / 2 for s in b["size"]]
            m = b.get("mass") or DENSITY * b["size"][0] * b["size"][1] * b["size"][2]
            w, x, y, z = b["quaternion"]
            shape = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=h, physicsClientId=self.c)
            i = pb.createMultiBody(m, shape, basePosition=b["position"], baseOrientation=[x, y, z, w],
                                   physicsClientId=self.c)
            pb.changeDynamics(i, -1, restitution=0, rollingFriction=0, spinningFriction=0,
                              linearDamping=0, angularDamping=0,
                              activationState=pb.ACTIVATION_STATE_DISABLE_SLEEPING, physicsClientId=self.c)
            self.ids.append(i)
            self.half.append(h)
            self.mass.append(m)
        self.inertia = [pb.getDynamicsInfo(i, -1, physicsClientId=self.c)[2] for i in self.ids]
        start = self.corners()
        self.friction(0.5)
        self.run(SETTLE_S)
        self.drift = max(dist(a, b) for a, b in zip(start, self.corners()))
        for i in self.ids:
            pb.resetBaseVelocity(i, [0, 0, 0], [0, 0, 0], physicsClientId=self.c)
        self.state = pb.saveState(physicsClientId=self.c)
        self.rest_m = {}

    def friction(self, mu):
        for i in [self.table] + self.ids:
            pb.changeDynamics(i, -1, lateralFriction=math.sqrt(mu), physicsClientId=self.c)

    def corners(self):
        out = []
        for i, h in zip(self.ids, self.half):
            p, q = pb.getBasePositionAndOrientation(i, physicsClientId=self.c)
            r = pb.getMatrixFromQuaternion(q)
            pts = []
            for sx in (-1, 1):
                for sy in (-1, 1):
                    for sz in (-1, 1):
                        l = (sx * h[0], sy * h[1], sz * h[2])
                        pts.append(tuple(p[j] + r[3 * j] * l[0] + r[3 * j + 1] * l[1] + r[3 * j + 2] * l[2]
                                         for j in range(3)))
            out.append(pts)
        return out

    def run(self, seconds, each=None):
        for k in range(round(seconds / DT)):
            if each:
                each(k * DT)
            pb.stepSimulation(physicsClientId=self.c)

    def moved(self, skip=None):
        """Largest corner displacement (m) of any block but `skip` since the settled state."""
        now = self.corners()
        return max((dist(a, b) for k, (a, b) in enumerate(zip(self.start, now)) if k != skip), default=0.0)

    def restore(self, mu):
        pb.restoreState(self.state, physicsClientId=self.c)
        self.friction(mu)
        self.start = self.corners()

    def rest(self, mu):
        self.restore(mu)
        self.run(math.sqrt(2 * DIST / ACCEL))
        return self.moved()

    def extract(self, target, direction, mu):
        self.restore(mu)
        i = self.ids[target]
        p0, q0 = pb.getBasePositionAndOrientation(i, physicsClientId=self.c)
        u = UNIT[direction]
        m = self.mass[target] * HEAVY
        pb.changeDynamics(i, -1, mass=m, localInertiaDiagonal=[v * HEAVY for v in self.inertia[target]],
                          physicsClientId=self.c)

        def drive(t):
            s = min(0.5 * ACCEL * t * t, DIST)
            v = ACCEL * t if 0.5 * ACCEL * t * t < DIST else 0.0
            pb.resetBasePositionAndOrientation(i, [p0[j] + u[j] * s for j in range(3)], q0, physicsClientId=self.c)
            pb.resetBaseVelocity(i, [u[j] * v for j in range(3)], [0, 0, 0], physicsClientId=self.c)
            pb.applyExternalForce(i, -1, [0, 0, m * G], [0, 0, 0], pb.LINK_FRAME, physicsClientId=self.c)

        self.run(math.sqrt(2 * DIST / ACCEL), drive)
        d = self.moved(skip=target)
        pb.changeDynamics(i, -1, mass=self.mass[target], localInertiaDiagonal=self.inertia[target],
                          physicsClientId=self.c)
        return d

    def share(self, target, mu, hold_s=0.3):
        """After the target has been held still for `hold_s` as `extract` holds it, the largest
        share of any block resting on it of that block's support (the vertical part of the contact
        force from the bodies below it, the table included) that the target carries; None when nothing rests on it. Bullet's side of
        `examples/load_share.rs`."""
        self.restore(mu)
        i = self.ids[target]
        p0, q0 = pb.getBasePositionAndOrientation(i, physicsClientId=self.c)
        m = self.mass[target] * HEAVY
        pb.changeDynamics(i, -1, mass=m, localInertiaDiagonal=[v * HEAVY for v in self.inertia[target]],
                          physicsClientId=self.c)

        def hold(_):
            pb.resetBasePositionAndOrientation(i, p0, q0, physicsClientId=self.c)
            pb.resetBaseVelocity(i, [0, 0, 0], [0, 0, 0], physicsClientId=self.c)
            pb.applyExternalForce(i, -1, [0, 0, m * G], [0, 0, 0], pb.LINK_FRAME, physicsClientId=self.c)

        self.run(hold_s, hold)
        z = [pb.getBasePositionAndOrientation(b, physicsClientId=self.c)[0][2] for b in self.ids]

        def normal(a, b):
            # The vertical part, as SimWorld::support_share takes it.
            return sum(c[9] * abs(c[7][2]) for c in pb.getContactPoints(bodyA=a, bodyB=b, physicsClientId=self.c))

        best = None
        for j, bj in enumerate(self.ids):
            on_target = normal(i, bj)
            if j == target or z[j] <= z[target] or on_target < 1e-6:
                continue
            support = normal(self.table, bj) + sum(
                normal(bk, bj) for k, bk in enumerate(self.ids) if k != j and z[k] < z[j])
            s = on_target / max(support, 1e-12)
            best = s if best is None else max(best, s)
        pb.changeDynamics(i, -1, mass=self.mass[target], localInertiaDiagonal=self.inertia[target],
                          physicsClientId=self.c)
        return best

    def judge(self, target, direction, mu):
        """The extraction's largest displacement of another block (m), or why Bullet cannot
        judge it here: the scene or, at this friction, its null experiment moves."""
        if self.drift > DRIFT_TOL:
            return "scene not reproduced"
        if mu not in self.rest_m:
            self.rest_m[mu] = self.rest(mu)
        if self.rest_m[mu] > REST_TOL:
            return "moves at rest"
        return self.extract(target, direction, mu)

    def close(self):
        pb.disconnect(physicsClientId=self.c)


def fill_shares(w, rows, later):
    """With `--shares`, each row's Bullet share as its last cell, taken after every judgement of
    the scene: a share experiment run between two extractions changes the later one slightly
    (`restoreState` does not bring back everything a step depends on)."""
    if "--shares" not in sys.argv:
        return
    for i, target, mu in later:
        s = w.share(target, mu)
        rows[i][-1] = "-" if s is None else f"{s:.4f}"


def by_scene(items, scene_of):
    """`items` grouped by scene, in scene order."""
    out = collections.defaultdict(list)
    for it in items:
        out[scene_of(it)].append(it)
    return sorted(out.items())


def dist(a, b):
    return max(math.dist(x, y) for x, y in zip(a, b))


def population(labels):
    """Every skill-labelled Jenga direction triple (scene, target, direction, friction, mu, ours
    m), whether or not the referee could judge it."""
    out = []
    for line in open(labels):
        r = json.loads(line)
        if r["key"]["kind"] != "jenga":
            continue
        for d in (r.get("skill") or {}).get("directions", []):
            for o in d["outcomes"]:
                out.append((r["scene"], r["target"], d["direction"], o["friction"], o["mu"],
                            o["max_displacement_m"]))
    return out


def main_population(scenes, labels, k, seed):
    """Rapier against Bullet on K random triples of the whole population, outside both bands."""
    pop = population(labels)
    random.Random(seed).shuffle(pop)
    tally = collections.Counter()
    safe = collections.Counter()
    rows = []
    for sid, triples_of_scene in by_scene(pop[:k], lambda t: t[0]):
        w = World(scenes[sid])
        later = []
        for _, target, direction, fr, mu, ours in triples_of_scene:
            b = w.judge(target, direction, mu)
            if isinstance(b, str):
                tally[b] += 1
                continue
            rows.append([sid, target, direction, fr, ours * 1e3, b * 1e3, "-"])
            later.append((len(rows) - 1, target, mu))
            side = "UP" if direction == "UP" else "sideways"
            safe[(side, "judged")] += 1
            safe[(side, "rapier")] += ours <= EXT
            safe[(side, "bullet")] += b <= EXT
            if band(ours) or band(b):
                tally["band"] += 1
            else:
                tally["agree" if (b <= EXT) == (ours <= EXT) else
                      "ours safe, bullet not" if ours <= EXT else "bullet safe, ours not"] += 1
        fill_shares(w, rows, later)
        w.close()
    clear = tally["agree"] + tally["ours safe, bullet not"] + tally["bullet safe, ours not"]
    print(f"random Jenga direction triples: {min(k, len(pop))} of {len(pop)}; " + ", ".join(
        f"{n} {v}" for n, v in sorted(tally.items())))
    print(f"rapier and bullet agree on {tally['agree'] / max(1, clear):.1%} of the {clear} outside both bands")
    for side in ("UP", "sideways"):
        n = max(1, safe[(side, "judged")])
        print(f"  {side}: {safe[(side, 'judged')]} judged, safe in rapier {safe[(side, 'rapier')] / n:.1%}, "
              f"in bullet {safe[(side, 'bullet')] / n:.1%}")
    if "--rows" in sys.argv:
        for r in rows:
            print("  scene %d target %d %s %s: rapier %.2f mm, bullet %.2f mm, bullet share %s" % tuple(r))


def triples(labels):
    """(scene, target, direction, friction, mu, ours m, referee m) of the Jenga direction triples
    outside the band, split into disagreements and agreements."""
    dis, agr = [], []
    for line in open(labels):
        r = json.loads(line)
        c = r.get("cross_check")
        if not c or r["key"]["kind"] != "jenga" or r.get("extraction", "kinematic") != "kinematic":
            continue
        ours = {}
        for d in (r.get("skill") or {}).get("directions", []):
            for o in d["outcomes"]:
                ours[(d["direction"], o["friction"])] = o
        for x in c.get("directions", []):
            o = ours.get((x["direction"], x["friction"]))
            if o is None or band(o["max_displacement_m"]) or band(x["max_displacement_m"]):
                continue
            t = (r["scene"], r["target"], x["direction"], x["friction"], o["mu"],
                 o["max_displacement_m"], x["max_displacement_m"])
            (agr if x["agrees"] else dis).append(t)
    return dis, agr


def arg(name, default=None, cast=str):
    return cast(sys.argv[sys.argv.index(name) + 1]) if name in sys.argv else default


def main_judge(scenes, labels, out, seed):
    """`--judge OUT.jsonl`: Bullet's displacement verdict on every skill-labelled Jenga triple
    (`--sideways`: sideways pulls only), or on `--sample K` of them drawn at random in equal
    numbers from each layer count; `--part I/N` takes every N-th scene from the I-th (run N
    processes side by side). One JSON line per triple: scene, target, direction, friction,
    mu, bullet_m (null when Bullet cannot judge it) and why."""
    pop = []
    for line in open(labels):
        r = json.loads(line)
        if r["key"]["kind"] != "jenga":
            continue
        for d in (r.get("skill") or {}).get("directions", []):
            if "--sideways" in sys.argv and d["direction"] == "UP":
                continue
            for o in d["outcomes"]:
                pop.append((r["scene"], r["target"], d["direction"], o["friction"], o["mu"],
                            r["key"]["param"]))
    k = arg("--sample", None, int)
    if k is not None:
        rng = random.Random(seed)
        heights = sorted({t[5] for t in pop})
        picked = []
        for i, h in enumerate(heights):
            of_h = [t for t in pop if t[5] == h]
            rng.shuffle(of_h)
            picked += of_h[:k // len(heights) + (1 if i < k % len(heights) else 0)]
        pop = picked
    part, parts = map(int, arg("--part", "0/1").split("/"))
    groups = by_scene(pop, lambda t: t[0])
    with open(out, "w") as f:
        for n, (sid, ts) in enumerate(groups):
            if n % parts != part:
                continue
            w = World(scenes[sid])
            for _, target, direction, fr, mu, _h in ts:
                b = w.judge(target, direction, mu)
                row = {"scene": sid, "target": target, "direction": direction, "friction": fr,
                       "mu": mu, "bullet_m": None if isinstance(b, str) else b,
                       "why": b if isinstance(b, str) else "judged"}
                f.write(json.dumps(row) + "\n")
                f.flush()
            w.close()


def main():
    scenes_path, labels = sys.argv[1], sys.argv[2]
    k = int(sys.argv[sys.argv.index("--agreements") + 1]) if "--agreements" in sys.argv else 200
    seed = int(sys.argv[sys.argv.index("--seed") + 1]) if "--seed" in sys.argv else 0
    scenes = {s["id"]: s for s in map(json.loads, open(scenes_path))}
    if "--judge" in sys.argv:
        return main_judge(scenes, labels, arg("--judge"), seed)
    if "--population" in sys.argv:
        return main_population(scenes, labels, int(sys.argv[sys.argv.index("--population") + 1]), seed)
    dis, agr = triples(labels)
    random.Random(seed).shuffle(agr)
    cases = [(t, "disagree") for t in dis] + [(t, "agree") for t in agr[:k]]
    tally = collections.Counter()
    rows = []
    for sid, cases_of_scene in by_scene(cases, lambda c: c[0][0]):
        w = World(scenes[sid])
        later = []
        for t, kind in cases_of_scene:
            _, target, direction, fr, mu, ours, ref = t
            ours_safe, ref_safe = ours <= EXT, ref <= EXT
            cls = kind if kind == "agree" else ("ours safe" if ours_safe else "referee safe")
            b = w.judge(target, direction, mu)
            if isinstance(b, str):
                tally[(cls, b)] += 1
                continue
            mine = b <= EXT
            if band(b):
                side = "band"
            elif ours_safe == ref_safe:
                side = "with both" if mine == ours_safe else "against both"
            else:
                side = "with rapier" if mine == ours_safe else "with mujoco"
            tally[(cls, side)] += 1
            rows.append([sid, target, direction, fr, ours * 1e3, ref * 1e3, b * 1e3, cls, side, "-"])
            later.append((len(rows) - 1, target, mu))
        fill_shares(w, rows, later)
        w.close()
    print("class (outside the band)   bullet: " + " / ".join(
        SIDES))
    for cls in ("ours safe", "referee safe", "agree"):
        n = sum(v for (c, _), v in tally.items() if c == cls)
        cells = [tally[(cls, s)] for s in SIDES]
        print(f"  {cls:14s} {n:5d} cases: " + " / ".join(map(str, cells)))
    if "--rows" in sys.argv:
        for r in rows:
            print("  scene %d target %d %s %s: rapier %.2f mm, mujoco %.2f mm, bullet %.2f mm (%s, %s)"
                  " bullet share %s" % tuple(r))


if __name__ == "__main__":
    main()
