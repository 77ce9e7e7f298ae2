#!/usr/bin/env python3
# SPDX-License-Identifier: Apache-2.0
"""Writes a binary PLY of particles for the spheres-from-points benchmarks.

    python3 scripts/make_particles.py COUNT OUT.ply [--voxel V] [--ball R] [--seed S]

COUNT centres uniform in the ball of radius R (default 0.3) around the origin, radii (the PLY
`radius` property) uniform in [1.5, 3] voxels of size V (default 1/1024). Deterministic: Python's
Mersenne Twister with seed S (default 20261217), rejection sampling from the cube. Binary little
endian float32, 16 bytes a particle. The same file feeds `lskit build` (a `spheres` node),
`bench_particles` (lskit vs OpenVDB's ParticlesToLevelSet in-process) and `vdb_tool -read`.
"""
import argparse
import random
import struct


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("count", type=int)
    ap.add_argument("out")
    ap.add_argument("--voxel", type=float, default=1.0 / 1024)
    ap.add_argument("--ball", type=float, default=0.3)
    ap.add_argument("--seed", type=int, default=20261217)
    ap.add_argument("--no-radius", action="store_true",
                    help="write x y z only (for vdb_tool -points2ls, whose radius is one number); "
                         "the same centres as with radii")
    a = ap.parse_args()
    rng = random.Random(a.seed)
    pack = struct.Struct("<3f" if a.no_radius else "<4f").pack
    rows = []
    while len(rows) < a.count:
        x, y, z = (rng.uniform(-1, 1) for _ in range(3))
        if x * x + y * y + z * z > 1:
            continue
        r = rng.uniform(1.5, 3.0) * a.voxel
        rows.append(pack(a.ball * x, a.ball * y, a.ball * z) if a.no_radius else pack(a.ball * x, a.ball * y, a.ball * z, r))
    header = (
        "ply\nformat binary_little_endian 1.0\n"
        f"comment {a.count} particles in a ball of radius {a.ball}, radius 1.5-3 voxels of {a.voxel!r}, seed {a.seed}\n"
        f"element vertex {a.count}\nproperty float x\nproperty float y\nproperty float z\n"
        + ("" if a.no_radius else "property float radius\n") + "end_header\n"
    )
    with open(a.out, "wb") as f:
        f.write(header.encode("ascii"))
        f.write(b"".join(rows))


if __name__ == "__main__":
    main()
