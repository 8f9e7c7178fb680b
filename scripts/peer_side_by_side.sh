#!/usr/bin/env bash
# scage's depth and map kernels (GPU and CPU twin) beside the peers (Open3D/Embree
# ray casting, OctoMap insertPointCloud) on the same real meshes and poses, in one
# run, repeated. Needs ../shared and the peers' venv (see ../shared/peers/peer_bench.py):
#   PEER_PY=/tmp/peers/bin/python SCAGE=target/release/scage bash scripts/peer_side_by_side.sh
set -euo pipefail
cd "$(dirname "$0")/.."
SCAGE=${SCAGE:-target/release/scage}
PEER_PY=${PEER_PY:-/tmp/peers/bin/python}
REAL=../shared/data/real
for M in "$REAL/van_gogh_room/van-gogh-room.mesh.ply z" "$REAL/space_ship_hallway/space_ship_hallway.glb y"; do
  set -- $M
  read -r -a P <<<"$("$PEER_PY" scripts/peer_poses.py "$1" "$2" 8)"
  for i in 1 2; do
    r=$("$SCAGE" profile render --scene "$1" "${P[@]}" --repeats 5 2>/dev/null | python3 -c 'import json,sys; d=json.load(sys.stdin); print("depth gpu %.2f cpu_twin %.2f Mrays/s" % (d["gpu_mrays_per_s"], d["cpu_mrays_per_s"]))')
    m=$("$SCAGE" profile map --scene "$1" "${P[@]}" --repeats 3 2>/dev/null | python3 -c 'import json,sys; d=json.load(sys.stdin); print("integrate gpu %.2f Mrays/s (mean %.1f ms/frame, median frame %.1f ms = %.2f Mrays/s; mirror synced every frame %.1f ms/frame; one sync %.1f ms) cpu_twin %.2f Mrays/s (median frame %.1f ms); gain gpu %.2f cpu_twin %.2f Mrays/s; %.1f MiB/M voxels; twins agree %s" % (d["gpu_integrate_mrays_per_s"], d["gpu_integrate_ms_per_frame"], d["gpu_integrate_ms_median_frame"], d["gpu_integrate_mrays_per_s_median_frame"], d["gpu_integrate_synced_ms_per_frame"], d["gpu_mirror_sync_ms"], d["cpu_twin_integrate_mrays_per_s"], d["cpu_twin_integrate_ms_median_frame"], d["gpu_gain_mrays_per_s"], d["cpu_twin_gain_mrays_per_s"], d["gpu_mib_per_million_observed_voxels"], d["twins_agree"]))')
    p=$("$PEER_PY" ../shared/peers/peer_bench.py "$1" --up "$2" --poses 8 2>/dev/null | python3 -c 'import json,sys; d=json.load(sys.stdin); print("open3d %.2f Mrays/s (%.1f ms), octomap %.2f Mrays/s (median frame %.0f ms, %.0f valid pixels)" % (d["open3d_mrays_per_s"], d["open3d_cast_rays_ms_median"], d["octomap_mrays_per_s"], d["octomap_insert_ms_median"], d["valid_pixels_median"]))')
    echo "$(basename "$1") run $i | $r | $m | $p"
  done
done
