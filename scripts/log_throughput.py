#!/usr/bin/env python3
"""Map-integration throughput on a real RGB-D log: scage (`scage map --frames`)
beside OctoMap (`pyoctomap`'s insertPointCloud at the same voxel size and
range), on the same frames, in one run.

Set-up (once, outside the project):
    python3 -m venv /tmp/peers && /tmp/peers/bin/pip install pyoctomap numpy pillow
Run:
    /tmp/peers/bin/python scripts/log_throughput.py LOG [--scage target/release/scage]
        [--up y] [--repeat 3] [--voxel 0.05] [--max-depth 5]

LOG is a Redwood-layout folder (depth/*.png in millimetres, trajectory.log,
camera*.json), e.g. ../shared/data/real/redwood_livingroom_rgbd. Both tools
integrate every frame in order; scage's time per frame is its
`metrics.json` `integrate_ms` (upload, GPU back-projection, ray casting,
P̃ and the CPU mirror), OctoMap's is insertPointCloud alone (the numpy
back-projection is not counted). `--repeat` maps the log that many times
(fresh maps) and reports the medians over all frames. Prints JSON.
"""
import argparse, glob, json, os, statistics, subprocess, sys, tempfile, time

import numpy as np
from PIL import Image


def redwood(log):
    depth = sorted(glob.glob(os.path.join(log, 'depth', '*.png')))
    rows = [l.split() for l in open(os.path.join(log, 'trajectory.log')) if l.strip()]
    poses = [np.array(rows[i + 1:i + 5], float) for i in range(0, len(rows), 5)]
    cam = json.load(open(sorted(glob.glob(os.path.join(log, 'camera*.json')))[0]))
    k = cam['intrinsic_matrix']  # column-major
    return depth, poses, (k[0], k[4], k[6], k[7])


def octomap_ms(depth, poses, intr, voxel, max_depth):
    import pyoctomap
    fx, fy, cx, cy = intr
    tree = pyoctomap.OcTree(voxel)
    out = []
    for path, T in zip(depth, poses):
        z = np.asarray(Image.open(path), np.float64) / 1000.0
        v, u = np.indices(z.shape)
        ok = (z > 0) & (z <= max_depth)
        pc = np.stack([(u - cx) / fx * z, (v - cy) / fy * z, z], -1)[ok]
        pw = pc @ T[:3, :3].T + T[:3, 3]
        t0 = time.perf_counter()
        tree.insertPointCloud(pw, T[:3, 3].copy(), max_depth)
        out.append(1e3 * (time.perf_counter() - t0))
    return out


def scage_ms(scage, log, up, max_depth):
    with tempfile.TemporaryDirectory() as out:
        cmd = [scage, 'map', '--frames', log, '--max-depth', str(max_depth), '--out', out]
        if up:
            cmd += ['--up', up]
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        m = json.load(open(os.path.join(out, 'metrics.json')))
        return m['integrate_ms'], m['decode_ms']


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument('log')
    ap.add_argument('--scage', default='target/release/scage')
    ap.add_argument('--up', default=None)
    ap.add_argument('--repeat', type=int, default=3)
    ap.add_argument('--voxel', type=float, default=0.05)
    ap.add_argument('--max-depth', type=float, default=5.0)
    a = ap.parse_args()
    depth, poses, intr = redwood(a.log)
    if len(depth) != len(poses) or not depth:
        sys.exit(f'{a.log}: {len(depth)} depth images, {len(poses)} poses')
    w, h = Image.open(depth[0]).size
    sc, oc, dec = [], [], []
    for _ in range(a.repeat):
        s, d = scage_ms(a.scage, a.log, a.up, a.max_depth)
        sc += s
        dec += d
        oc += octomap_ms(depth, poses, intr, a.voxel, a.max_depth)
    res = {
        'log': a.log, 'frames': len(depth), 'repeat': a.repeat, 'width': w, 'height': h,
        'voxel_m': a.voxel, 'max_depth_m': a.max_depth,
        'scage_integrate_ms_median': statistics.median(sc),
        'scage_decode_ms_median': statistics.median(dec),
        'octomap_insert_ms_median': statistics.median(oc),
    }
    res['scage_frames_per_s'] = 1e3 / res['scage_integrate_ms_median']
    res['octomap_frames_per_s'] = 1e3 / res['octomap_insert_ms_median']
    res['speedup_scage_over_octomap'] = res['octomap_insert_ms_median'] / res['scage_integrate_ms_median']
    print(json.dumps(res, indent=1))


if __name__ == '__main__':
    main()
