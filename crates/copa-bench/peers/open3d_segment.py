"""Peer of the `perception` benchmark: Open3D plane segmentation and DBSCAN clustering.

Usage: open3d_segment.py DIR ROUNDS THRESHOLD EPS MIN_HEIGHT MAX_HEIGHT
DIR holds cloud_K.npy files (float32, N x 3, world frame, metres). For each cloud: segment_plane
(RANSAC, 3-point samples, 1000 iterations), keep the points between MIN_HEIGHT and MAX_HEIGHT above
the plane, cluster_dbscan(eps=EPS, min_points=5). Prints one JSON line with the median time per
cloud (milliseconds) and the cluster counts.
"""
import glob
import json
import os
import sys
import time

import numpy as np
import open3d as o3d


def segment(points, threshold, eps, lo, hi):
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    plane, _ = pcd.segment_plane(distance_threshold=threshold, ransac_n=3, num_iterations=1000)
    a, b, c, d = plane
    if c < 0:
        a, b, c, d = -a, -b, -c, -d
    height = points @ np.array([a, b, c]) + d
    keep = np.nonzero((height > lo) & (height < hi))[0]
    above = pcd.select_by_index(keep)
    labels = np.asarray(above.cluster_dbscan(eps=eps, min_points=5))
    return int(labels.max() + 1) if labels.size else 0


def main():
    folder, rounds = sys.argv[1], int(sys.argv[2])
    threshold, eps, lo, hi = (float(x) for x in sys.argv[3:7])
    o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)
    files = sorted(glob.glob(os.path.join(folder, "cloud_*.npy")))
    times, clusters = [], []
    for f in files:
        points = np.load(f).astype(np.float64)
        per = []
        for _ in range(rounds):
            t = time.perf_counter()
            n = segment(points, threshold, eps, lo, hi)
            per.append((time.perf_counter() - t) * 1e3)
        times.append(float(np.median(per)))
        clusters.append(n)
    print(json.dumps({"segment_ms": times, "clusters": clusters, "open3d": o3d.__version__}))


if __name__ == "__main__":
    main()
