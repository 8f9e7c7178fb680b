"""Print the camera poses of ../shared/peers/peer_bench.py as scage `--pose x,y,z,yaw_deg` arguments,
so `scage profile render|map` and the peers time the same mesh and poses.

    python3 scripts/peer_poses.py MESH z|y N      (needs peer_bench's Python environment: trimesh, numpy)
"""
import math, os, sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), '..', '..', 'shared', 'peers'))
import peer_bench as pb  # noqa: E402

mesh, up, n = sys.argv[1], sys.argv[2], int(sys.argv[3])
V, _ = pb.load(mesh, up)
out = []
for i, T in enumerate(pb.poses(V, n)):
    x, y, z = T[:3, 3]
    out.append(f"--pose={x:.6f},{y:.6f},{z:.6f},{math.degrees(2 * math.pi * i / n):.6f}")
print(" ".join(out))
