"""Dev analysis (README.md "The misses by pull direction"): the triples the load-share rule alone
decides (Rapier share 0.3-0.4, nothing moved), by the pull against the target's long axis and
friction: both engines safe / both unsafe / split. Run where dev.jsonl, scenes.jsonl and
bullet{0,1}.jsonl are."""
import collections
import json
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "..", "scripts"))
import label_check as lc
recs = lc.load('dev.jsonl')
labels = lc.triples(recs)
mj, _ = lc.referee(recs)
bl = lc.bullet(['bullet0.jsonl', 'bullet1.jsonl'])
scenes = {s['id']: s for s in map(json.loads, open('scenes.jsonl'))}
def long_axis_world(q):
    w, x, y, z = q
    # The block's own x axis (its length) in the world.
    ax = (1 - 2 * (y * y + z * z), 2 * (x * y + w * z))
    return 'x' if abs(ax[0]) > abs(ax[1]) else 'y'
tab = collections.Counter()
for k in labels:
    if k not in mj or k not in bl or k[2] == 'UP':
        continue
    safe, disp, p, share = labels[k]
    if share is None or disp > lc.EXT or not (0.3 <= share < 0.4):
        continue
    b = scenes[k[0]]['blocks'][k[1]]
    axis = long_axis_world(b['quaternion'])
    pull_axis = 'y' if k[2] in ('FW', 'BK') else 'x'
    rel = 'along' if axis == pull_axis else 'across'
    verdict = 'safe' if mj[k] and bl[k] else ('unsafe' if not mj[k] and not bl[k] else 'split')
    tab[(rel, k[3], verdict)] += 1
for rel in ('along', 'across'):
    print(rel, ' '.join('%s: %d/%d/%d' % (f, tab[(rel, f, 'safe')], tab[(rel, f, 'unsafe')], tab[(rel, f, 'split')]) for f in lc.FRICTIONS))
