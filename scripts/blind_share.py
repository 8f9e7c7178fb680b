#!/usr/bin/env python3
"""Share of anomalous points near the driven path, from an episode folder.

usage: scripts/blind_share.py EPISODE_DIR [EPISODE_DIR ...]
       scripts/blind_share.py --map STEPS_CSV N ANOMALY_DIR [ANOMALY_DIR ...]

EPISODE_DIR is the --out of `scage explore --dump-anomalies`: it reads
anomalies/anomaly_NNN.ply (P̃ coloured by score with the turbo map) and
steps.csv (the camera positions). For every third dump it prints the points
with s > 0.5, the share of them on the floor (lowest 2 % of z + 0.15 m) and
ceiling (highest 2 % − 0.15 m), and the share on floor or ceiling within
1.8 m / 2.0 m (horizontally) of any position of the whole trajectory: the
level camera's blind disks plus a margin (docs/benchmarks.md, "The sensor's
blind cones"). The score is recovered from the colour, so it is approximate.

With --map, each ANOMALY_DIR is the --out of one `scage anomalies` run (its
anomaly.ply) whose map was made from the first N poses of STEPS_CSV, as
scripts/prior_eval.sh makes its frontier maps: the same shares for one map
scored by different weights.
Needs numpy.
"""
import csv
import glob
import sys

import numpy as np

T = np.linspace(0, 1, 256)
# A polynomial fit of the turbo map (the dumps use colorous::TURBO; nearest
# colour gives the score to about 0.01).
R = 0.13572138 + T * (4.61539260 + T * (-42.66032258 + T * (132.13108234 + T * (-152.94239396 + T * 59.28637943))))
G = 0.09140261 + T * (2.19418839 + T * (4.84296658 + T * (-14.18503333 + T * (4.27729857 + T * 2.82956604))))
B = 0.10667330 + T * (12.64194608 + T * (-60.58204836 + T * (110.36276771 + T * (-89.90310912 + T * 27.34824973))))
LUT = np.clip(np.stack([R, G, B], 1), 0, 1) * 255


def read_ply(path):
    data = open(path, 'rb').read()
    start = data.index(b'end_header\n') + len(b'end_header\n')
    header = data[:start].decode()
    n = int(next(l for l in header.split('\n') if l.startswith('element vertex')).split()[2])
    dt = np.dtype([('x', '<f4'), ('y', '<f4'), ('z', '<f4'), ('r', 'u1'), ('g', 'u1'), ('b', 'u1')])
    return np.frombuffer(data[start:start + n * dt.itemsize], dt)


def scores(v):
    c = np.stack([v['r'], v['g'], v['b']], 1).astype(float)
    s = np.empty(len(v))
    for k in range(0, len(v), 20000):
        d = ((c[k:k + 20000, None, :] - LUT[None]) ** 2).sum(2)
        s[k:k + 20000] = T[d.argmin(1)]
    return s


def shares(label, v, path):
    high = scores(v) > 0.5
    z = v['z']
    floor = z < np.percentile(z, 2) + 0.15
    ceiling = z > np.percentile(z, 98) - 0.15
    xy = np.stack([v['x'], v['y']], 1)
    near = np.full(len(v), np.inf)
    for p in path[::5]:
        near = np.minimum(near, np.linalg.norm(xy - p, axis=1))
    blind = (floor & (near < 1.8)) | (ceiling & (near < 2.0))
    n = max(1, high.sum())
    print(f'{label} above τ {high.sum()}: floor {(high & floor).sum() / n:.2f}, '
          f'ceiling {(high & ceiling).sum() / n:.2f}, near the path {(high & blind).sum() / n:.2f}')


def positions(steps_csv, upto=None):
    rows = [r for r in csv.DictReader(open(steps_csv)) if upto is None or int(r['step']) <= upto]
    return np.array([[float(r['x_m']), float(r['y_m'])] for r in rows])


if sys.argv[1:2] == ['--map']:
    if len(sys.argv) < 5:
        sys.exit('usage: scripts/blind_share.py --map STEPS_CSV N ANOMALY_DIR [ANOMALY_DIR ...]')
    path = positions(sys.argv[2], int(sys.argv[3]))
    for d in sys.argv[4:]:
        shares(d, read_ply(f'{d}/anomaly.ply'), path)
    sys.exit(0)

for episode in sys.argv[1:]:
    path = positions(f'{episode}/steps.csv')
    for ply in sorted(glob.glob(f'{episode}/anomalies/anomaly_*.ply'))[::3]:
        shares(f'{episode} {ply[-7:-4]}', read_ply(ply), path)
