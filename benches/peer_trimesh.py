#!/usr/bin/env python3
"""The peer side of the normals/adjacency comparison (run by examples/perf_report.rs).

Loads an OFF file with trimesh (process=False, so vertices stay as written), times
angle-weighted vertex normals (face normals + face angles + weighted sum, from scratch each
run) and face adjacency, and writes the normals as little-endian f64 to OUT_NORMALS so the Rust
side can compare values. Prints one JSON line.

Install scipy beside trimesh and numpy: without it trimesh takes a much slower path (a 1M-triangle
run took over 9 minutes of CPU instead of seconds), and the peer rows would mean nothing.
"""
import json
import sys
import time

import numpy as np
import trimesh


def best_of(fn, runs):
    times = []
    for _ in range(runs):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    times.sort()
    return times[len(times) // 2], out


def main():
    path, out_normals = sys.argv[1], sys.argv[2]
    runs = int(sys.argv[3]) if len(sys.argv) > 3 else 5
    mesh = trimesh.load(path, process=False)

    def normals():
        m = trimesh.Trimesh(vertices=mesh.vertices, faces=mesh.faces, process=False)
        return m.vertex_normals

    def adjacency():
        m = trimesh.Trimesh(vertices=mesh.vertices, faces=mesh.faces, process=False)
        return m.face_adjacency

    t_norm, n = best_of(normals, runs)
    t_adj, adj = best_of(adjacency, runs)
    np.asarray(n, dtype="<f8").tofile(out_normals)
    print(json.dumps({
        "trimesh": trimesh.__version__,
        "numpy": np.__version__,
        "vertices": len(mesh.vertices),
        "faces": len(mesh.faces),
        "normals_s": t_norm,
        "adjacency_s": t_adj,
        "adjacency_pairs": int(len(adj)),
    }))


if __name__ == "__main__":
    main()
