#!/usr/bin/env python3
# SPDX-License-Identifier: Apache-2.0
"""Writes the example point file data/scenes/scatter.ply: 5,000 spheres scattered over a torus.

    python3 scripts/make_scatter.py [OUT.ply]

Deterministic (a fixed seed and Python's own Mersenne Twister, no NumPy): the centres lie on the
torus of major radius 0.7 and minor radius 0.25 around the z axis, jittered by up to 0.04, with
radii (the PLY `pscale` property, as Houdini writes it) uniform in [0.02, 0.06]. Binary little
endian, float32: 16 bytes a point, 80 KB for the file.
"""
import math
import random
import struct
import sys

COUNT = 5000
SEED = 20261217


def main() -> None:
    out = sys.argv[1] if len(sys.argv) > 1 else "data/scenes/scatter.ply"
    rng = random.Random(SEED)
    rows = []
    for _ in range(COUNT):
        u = rng.uniform(0, 2 * math.pi)
        v = rng.uniform(0, 2 * math.pi)
        ring = 0.7 + 0.25 * math.cos(v)
        p = [ring * math.cos(u), ring * math.sin(u), 0.25 * math.sin(v)]
        p = [c + rng.uniform(-0.04, 0.04) for c in p]
        rows.append(struct.pack("<4f", *p, rng.uniform(0.02, 0.06)))
    header = (
        "ply\nformat binary_little_endian 1.0\n"
        f"comment {COUNT} spheres on a torus, made by scripts/make_scatter.py (seed {SEED})\n"
        f"element vertex {COUNT}\nproperty float x\nproperty float y\nproperty float z\n"
        "property float pscale\nend_header\n"
    )
    with open(out, "wb") as f:
        f.write(header.encode("ascii"))
        f.write(b"".join(rows))


if __name__ == "__main__":
    main()
