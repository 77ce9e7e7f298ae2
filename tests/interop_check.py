#!/usr/bin/python3
# SPDX-License-Identifier: Apache-2.0
"""Reads a .vdb file written by `lskit build` with pyopenvdb (the OpenVDB project's own Python
bindings, not lskit code) and checks it against what the caller expects.

Usage:
  interop_check.py FILE EXPECTED_NAME [--voxel-size VS] [--background BG]
      [--active-voxels N] [--scene SCENE.json] [--creator TEXT] [--map-type NAME]
      [--index-to-world I,J,K=X,Y,Z] [--sample I,J,K=VALUE[:on|:off]] ...

Checks (only those whose expectations are given, except the first group which always runs):
  * the file holds exactly one grid, named EXPECTED_NAME, seen the same way by
    readAllGridMetadata (metadata only) and read (full grid);
  * gridClass is the level set class, valueTypeName is 'float';
  * the grid metadata dict has 'creator' and 'lskit_scene' (strings);
  * transform voxel size / map type / one index-to-world point, background, activeVoxelCount
    (full grid and the 'file_voxel_count' statistic of the metadata-only read);
  * 'lskit_scene' equals the text of SCENE.json byte for byte; 'creator' equals TEXT;
  * every active value lies within [-background, background];
  * sampled voxels via grid.getConstAccessor().getValue((i, j, k)) (and isValueOn) equal the
    given values after rounding both to float32.

Prints one JSON object (what was seen, the list of failures) on stdout and exits 0 when every
check passed, 1 when some check failed, 2 on bad usage, 3 when pyopenvdb cannot be imported.
"""

import argparse
import json
import math
import struct
import sys


def f32(x):
    """x rounded to the nearest float32 (the grid's value type)."""
    return struct.unpack("<f", struct.pack("<f", float(x)))[0]


def parse_triple(text, conv):
    parts = text.split(",")
    if len(parts) != 3:
        raise argparse.ArgumentTypeError("expected three comma-separated numbers, got %r" % text)
    return tuple(conv(p) for p in parts)


def parse_sample(text):
    """'I,J,K=VALUE[:on|:off]' -> ((i, j, k), value, active or None)."""
    try:
        coord, rest = text.split("=", 1)
        active = None
        if ":" in rest:
            rest, state = rest.split(":", 1)
            if state not in ("on", "off"):
                raise ValueError("state must be on or off")
            active = state == "on"
        return parse_triple(coord, int), float(rest), active
    except (ValueError, argparse.ArgumentTypeError) as e:
        raise argparse.ArgumentTypeError("bad --sample %r: %s" % (text, e))


def parse_point(text):
    try:
        coord, world = text.split("=", 1)
        return parse_triple(coord, int), parse_triple(world, float)
    except (ValueError, argparse.ArgumentTypeError) as e:
        raise argparse.ArgumentTypeError("bad --index-to-world %r: %s" % (text, e))


def jsonable(v):
    """Metadata values as JSON (tuples become lists; anything else becomes its repr)."""
    if isinstance(v, (bool, int, float, str)) or v is None:
        return v
    if isinstance(v, (tuple, list)):
        return [jsonable(x) for x in v]
    return repr(v)


def main(argv):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("file")
    ap.add_argument("expected_name")
    ap.add_argument("--voxel-size", type=float)
    ap.add_argument("--background", type=float)
    ap.add_argument("--active-voxels", type=int)
    ap.add_argument("--scene", help="scene file whose text must equal the lskit_scene metadata")
    ap.add_argument("--creator")
    ap.add_argument("--map-type", help="expected transform map type, e.g. UniformScaleMap")
    ap.add_argument("--index-to-world", type=parse_point, action="append", default=[])
    ap.add_argument("--sample", type=parse_sample, action="append", default=[])
    args = ap.parse_args(argv)

    report = {"file": args.file, "expected_name": args.expected_name, "failures": []}
    failures = report["failures"]

    def check(ok, message):
        if not ok:
            failures.append(message)
        return ok

    def finish():
        report["ok"] = not failures
        print(json.dumps(report, indent=2, sort_keys=True))
        sys.stdout.flush()
        return 0 if not failures else 1

    try:
        import pyopenvdb as vdb
    except ImportError as e:
        report["ok"] = False
        report["import_error"] = str(e)
        report["python"] = sys.executable
        print(json.dumps(report, indent=2, sort_keys=True))
        return 3
    report["pyopenvdb_library_version"] = list(vdb.LIBRARY_VERSION)

    # --- Metadata-only read (what a file browser or an importer's grid list sees).
    try:
        metas = vdb.readAllGridMetadata(args.file)
        file_meta = vdb.readMetadata(args.file)
    except Exception as e:  # pyopenvdb raises KeyError/IOError/RuntimeError variously
        failures.append("readAllGridMetadata failed: %s: %s" % (type(e).__name__, e))
        return finish()
    report["grid_count"] = len(metas)
    report["file_metadata"] = {k: jsonable(v) for k, v in dict(file_meta).items()}
    check(len(metas) == 1, "expected exactly 1 grid, found %d" % len(metas))
    names = [m.name for m in metas]
    report["grid_names"] = names
    if not check(args.expected_name in names, "no grid named %r (grids: %r)" % (args.expected_name, names)):
        return finish()
    meta = metas[names.index(args.expected_name)]

    md = dict(meta.metadata)
    report["metadata_types"] = {k: type(v).__name__ for k, v in md.items()}
    report["metadata"] = {k: (jsonable(v) if k != "lskit_scene" else "<%d chars>" % len(v))
                          for k, v in md.items() if k != "lskit_scene" or isinstance(v, str)}
    report["meta_only"] = {
        "gridClass": str(meta.gridClass),
        "valueTypeName": meta.valueTypeName,
        "activeVoxelCount": meta.activeVoxelCount(),
        "creator": meta.creator,
    }
    check(meta.gridClass == vdb.GridClass.LEVEL_SET,
          "metadata-only gridClass %r != %r" % (meta.gridClass, vdb.GridClass.LEVEL_SET))
    check(meta.valueTypeName == "float", "metadata-only valueTypeName %r != 'float'" % meta.valueTypeName)
    for key in ("creator", "lskit_scene"):
        if check(key in md, "metadata has no %r (keys: %r)" % (key, sorted(md))):
            check(isinstance(md[key], str), "metadata %r is a %s, not a string" % (key, type(md[key]).__name__))
    if args.creator is not None and "creator" in md:
        check(md["creator"] == args.creator, "creator %r != %r" % (md["creator"], args.creator))
        check(meta.creator == args.creator, "grid.creator %r != %r" % (meta.creator, args.creator))
    if args.scene is not None and isinstance(md.get("lskit_scene"), str):
        with open(args.scene, "rb") as fh:
            scene_text = fh.read().decode("utf-8")
        report["scene_text_matches"] = md["lskit_scene"] == scene_text
        check(md["lskit_scene"] == scene_text,
              "lskit_scene (%d chars) differs from the text of %s (%d chars)"
              % (len(md["lskit_scene"]), args.scene, len(scene_text)))
        try:
            json.loads(md["lskit_scene"])
        except ValueError as e:
            failures.append("lskit_scene is not valid JSON: %s" % e)
    if args.active_voxels is not None:
        # A metadata-only grid has no tree (activeVoxelCount() is 0); the count is in the
        # statistics metadata OpenVDB writes with each grid.
        if check("file_voxel_count" in md, "metadata has no 'file_voxel_count'"):
            check(md["file_voxel_count"] == args.active_voxels,
                  "file_voxel_count %r != %d" % (md["file_voxel_count"], args.active_voxels))

    # --- Full read.
    try:
        grid = vdb.read(args.file, args.expected_name)
    except Exception as e:
        failures.append("read(%r) failed: %s: %s" % (args.expected_name, type(e).__name__, e))
        return finish()
    bg = grid.background
    vs = tuple(grid.transform.voxelSize())
    lo, hi = grid.evalMinMax()
    report["grid"] = {
        "type": type(grid).__name__,
        "name": grid.name,
        "gridClass": str(grid.gridClass),
        "valueTypeName": grid.valueTypeName,
        "background": bg,
        "voxel_size": list(vs),
        "map_type": grid.transform.typeName,
        "active_voxels": grid.activeVoxelCount(),
        "leaf_count": grid.leafCount(),
        "bbox": [list(c) for c in grid.evalActiveVoxelBoundingBox()],
        "min_max": [lo, hi],
    }
    check(type(grid).__name__ == "FloatGrid", "read() returned a %s, not a FloatGrid" % type(grid).__name__)
    check(grid.name == args.expected_name, "name %r != %r" % (grid.name, args.expected_name))
    check(grid.gridClass == vdb.GridClass.LEVEL_SET, "gridClass %r is not a level set" % grid.gridClass)
    check(grid.valueTypeName == "float", "valueTypeName %r != 'float'" % grid.valueTypeName)
    if args.voxel_size is not None:
        check(all(math.isclose(v, args.voxel_size, rel_tol=1e-9) for v in vs),
              "voxel size %r != %r" % (vs, args.voxel_size))
    if args.map_type is not None:
        check(grid.transform.typeName == args.map_type,
              "transform map type %r != %r" % (grid.transform.typeName, args.map_type))
    for ijk, xyz in args.index_to_world:
        got = tuple(grid.transform.indexToWorld(ijk))
        check(all(math.isclose(g, e, rel_tol=1e-9, abs_tol=1e-12) for g, e in zip(got, xyz)),
              "indexToWorld(%r) = %r, expected %r" % (ijk, got, xyz))
    if args.background is not None:
        check(f32(bg) == f32(args.background), "background %r != %r" % (bg, args.background))
    if args.active_voxels is not None:
        check(grid.activeVoxelCount() == args.active_voxels,
              "activeVoxelCount %d != %d" % (grid.activeVoxelCount(), args.active_voxels))
    check(grid.activeVoxelCount() > 0, "the grid has no active voxels")
    check(-bg <= lo <= hi <= bg, "active values [%r, %r] leave the band [-%r, %r]" % (lo, hi, bg, bg))

    acc = grid.getConstAccessor()
    samples = []
    for ijk, expected, active in args.sample:
        got = acc.getValue(ijk)
        on = acc.isValueOn(ijk)
        ok = f32(got) == f32(expected) and (active is None or on == active)
        samples.append({"ijk": list(ijk), "expected": expected, "got": got, "on": on,
                        "expected_on": active, "ok": ok})
        check(ok, "voxel %r: got %r (%s), expected %r (%s)"
              % (ijk, got, "on" if on else "off", expected,
                 "any" if active is None else ("on" if active else "off")))
    report["samples"] = samples
    return finish()


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
