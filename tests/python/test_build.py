# SPDX-License-Identifier: Apache-2.0
"""lskit.build and lskit.Grid against `lskit build` and analytic answers; the errors."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import lskit
from conftest import CLI, SOURCE_DIR, run_cli

SPHERE = {"lskit": 1, "voxel_size": 0.05, "half_width": 3, "name": "ball",
          "shape": {"type": "sphere", "radius": 1, "center": [0.1, 0, 0]}}


@pytest.fixture(scope="module")
def ball():
    return lskit.build(SPHERE)


def test_grid_properties(ball):
    assert ball.name == "ball"
    assert ball.voxel_size == pytest.approx(0.05)
    assert ball.value_type == "float" and ball.grid_class == "level set"
    assert ball.background == pytest.approx(0.15)
    assert ball.active_voxel_count > 0
    (i0, i1), (w0, w1) = ball.bbox.index, ball.bbox.world
    # The band reaches 3 voxels beyond the surface: x from 0.1 - 1 - 0.15 to 0.1 + 1 + 0.15.
    assert w0[0] == pytest.approx(i0[0] * 0.05) and w1[2] == pytest.approx(i1[2] * 0.05)
    assert -1.05 - 0.05 <= w0[0] <= -1.05 + 0.05 and 1.25 - 0.05 <= w1[0] <= 1.25 + 0.05
    # The metadata: the dict as JSON, the creator.
    assert json.loads(ball.metadata["lskit_scene"]) == SPHERE
    assert ball.metadata["creator"] == lskit.version()


def test_active_voxels_dense_and_sample(ball):
    ijk, values = ball.active_voxels()
    assert ijk.dtype == np.int32 and ijk.shape == (ball.active_voxel_count, 3)
    assert values.dtype == np.float32 and values.shape == (ball.active_voxel_count,)
    # Exact distances at the voxel centres: |p - c| - 1 within float rounding.
    p = ijk * 0.05
    exact = np.linalg.norm(p - [0.1, 0, 0], axis=1) - 1
    assert np.max(np.abs(values - exact)) < 1e-6
    assert np.max(np.abs(values)) <= 0.15 + 1e-6
    # to_dense holds the same values at the same places, the background elsewhere.
    dense = ball.to_dense()
    (i0, i1) = ball.bbox.index
    assert dense.shape == tuple(b - a + 1 for a, b in zip(i0, i1))
    assert np.array_equal(dense[tuple((ijk - i0).T)], values)
    assert set(np.unique(np.abs(dense[np.abs(dense) > 0.15 - 1e-7]))) == {np.float32(0.15)}
    sub = ball.to_dense(bbox=((0, 0, 0), (1, 2, 3)))
    assert sub.shape == (2, 3, 4)
    # Trilinear samples between voxels: the exact distance within the interpolation error
    # (second derivative of |p| ~ 1/r: h^2 / 8 * 3 = 1e-3 for h = 0.05).
    rng = np.random.default_rng(1)
    d = rng.normal(size=(500, 3))
    pts = d / np.linalg.norm(d, axis=1)[:, None] * rng.uniform(0.95, 1.05, size=(500, 1)) + [0.1, 0, 0]
    s = ball.sample(pts)
    assert s.shape == (500,)
    assert np.max(np.abs(s - (np.linalg.norm(pts - [0.1, 0, 0], axis=1) - 1))) < 1.2e-3
    assert ball.sample(np.array([[10.0, 0, 0]]))[0] == pytest.approx(0.15)
    with pytest.raises(lskit.InputError, match=r"\(N, 3\)"):
        ball.sample(np.zeros((3, 2)))


def test_analyze_mean_curvature(ball):
    grids = ball.analyze(["mean_curvature", "normal"], order=4)
    assert set(grids) == {"mean_curvature", "normal"}
    h = grids["mean_curvature"]
    ijk, values = h.active_voxels()
    p = ijk * 0.05 - [0.1, 0, 0]
    r = np.linalg.norm(p, axis=1)
    near = np.abs(r - 1) < 0.05
    # H = 1/r at the voxel's own radius (the level sets of a distance are concentric spheres).
    assert np.max(np.abs(values[near] - 1 / r[near])) < 1e-3
    nijk, n = grids["normal"].active_voxels()
    assert n.shape == (grids["normal"].active_voxel_count, 3)
    q = nijk * 0.05 - [0.1, 0, 0]
    unit = q / np.linalg.norm(q, axis=1)[:, None]
    assert np.max(np.linalg.norm(n - unit, axis=1)) < 1e-3
    with pytest.raises(lskit.InputError, match="order"):
        ball.analyze(["mean_curvature"], order=3)
    with pytest.raises(lskit.InputError):
        ball.analyze(["curvy"])


def test_mesh(ball, tmp_path):
    m = ball.mesh()
    v, f, n = m.vertices, m.faces, m.normals
    assert v.shape[1] == 3 and f.shape[1] == 4 and n.shape == v.shape
    r = np.linalg.norm(v - [0.1, 0, 0], axis=1)
    assert np.max(np.abs(r - 1)) < 0.05 * 0.1
    assert np.max(np.linalg.norm(n - (v - [0.1, 0, 0]) / r[:, None], axis=1)) < 0.01
    assert f.min() >= 0 and f.max() < len(v)
    a = ball.mesh(adaptivity=0.5)  # adaptive: fewer vertices (quads, and triangles where volumeToMesh splits)
    assert len(a.vertices) < len(v) and a.faces.shape[1] in (3, 4) and a.faces.max() < len(a.vertices)
    t = ball.mesh(triangles=True)  # every quad split: (F, 3), twice the quads
    assert t.faces.shape == (2 * len(f), 3) and len(t.vertices) == len(v)
    m.write(tmp_path / "ball.ply" if False else str(tmp_path / "ball.ply"))
    assert (tmp_path / "ball.ply").read_bytes().startswith(b"ply\n")
    with pytest.raises(lskit.InputError):
        m.write(str(tmp_path / "ball.xyz"))


def test_render(ball, tmp_path):
    out = tmp_path / "ball.png"
    ball.render(str(out), color="mean_curvature", size=(64, 48))
    b = out.read_bytes()
    assert b[:8] == b"\x89PNG\r\n\x1a\n"
    assert int.from_bytes(b[16:20], "big") == 64 and int.from_bytes(b[20:24], "big") == 48


@pytest.mark.parametrize("options", [
    {},
    {"codec": "zip", "half": True},
    {"codec": "active", "fog": True, "grids": ["mean_curvature", "normal"], "order": 4},
])
def test_from_a_path_same_bytes_as_the_cli(tmp_path, scenes, options):
    """build(path).write(...) writes the bytes `lskit build` writes with the same options, all of
    them (lskit's files are reproducible: the header UUID is derived from the content)."""
    scene = scenes / "smooth_blend.json"
    args = ["--codec", options.get("codec", "blosc")]
    if options.get("half"):
        args.append("--half")
    if options.get("fog"):
        args.append("--fog")
    if options.get("grids"):
        args += ["--grids", ",".join(options["grids"]), "--order", str(options.get("order", 2))]
    run_cli("build", scene, "-o", tmp_path / "cli.vdb", "-q", *args)
    lskit.build(str(scene)).write(str(tmp_path / "py.vdb"), **options)
    assert (tmp_path / "py.vdb").read_bytes() == (tmp_path / "cli.vdb").read_bytes()
    # A pathlib.Path and the overrides work the same way.
    g = lskit.build(scene, voxel_size=0.05, half_width=2)
    assert g.voxel_size == pytest.approx(0.05) and g.background == pytest.approx(0.1)


def test_dict_and_string_give_the_same_values(scenes):
    path = scenes / "classic_csg.json"
    text = path.read_text()
    from_path = lskit.build(str(path), voxel_size=0.04)
    for scene in (json.loads(text), text):
        g = lskit.build(scene, voxel_size=0.04)
        a, b = g.active_voxels(), from_path.active_voxels()
        assert np.array_equal(a[0], b[0])
        assert a[1].tobytes() == b[1].tobytes()  # bit-identical


def test_python_scene_builds_like_json(scenes):
    cyl = lskit.cylinder(0.45, 2.5)
    shape = (lskit.box(1.5, rounding=0.08) & lskit.sphere(1.0)) - cyl.rotate([0, 90, 0]) - cyl.rotate([90, 0, 0]) - cyl
    g = lskit.build(shape.scene(voxel_size=0.04, name="classic_csg"))
    h = lskit.build(str(scenes / "classic_csg.json"), voxel_size=0.04)
    assert g.active_voxels()[1].tobytes() == h.active_voxels()[1].tobytes()


def test_scene_error_matches_the_cli(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"lskit": 1, "voxel_size": 0.1,
                               "shape": {"type": "union", "children": [{"type": "sphere", "radius": -1},
                                                                       {"type": "box", "size": [1, 1, 1]}]}}, indent=2))
    with pytest.raises(lskit.SceneError) as e:
        lskit.build(str(bad))
    err = e.value
    assert err.pointer == "/shape/children/0/radius"
    assert err.line == 9 and err.column > 0  # the line of "radius": -1 in the indented file
    assert err.file == str(bad)
    r = run_cli("build", bad, "-o", tmp_path / "x.vdb", check=False)
    assert r.returncode == 2
    assert r.stderr.strip() == "lskit: error: " + str(err)
    assert isinstance(err, lskit.InputError) and isinstance(err, lskit.Error)
    # From a dict: the same pointer, the JSON text as the dict was dumped.
    with pytest.raises(lskit.SceneError) as e:
        lskit.build({"lskit": 1, "voxel_size": 0.1, "shape": {"type": "sphere", "radius": 0}})
    assert e.value.pointer == "/shape/radius" and "<scene dict>" in str(e.value)
    with pytest.raises(lskit.SceneError) as e:
        lskit.build('{"lskit": 1, "voxel_size": 0.1, "shape": {"type": "sphere" "radius": 1}}')
    assert e.value.pointer == "" and e.value.line == 1 and e.value.column > 0 and "syntax" in str(e.value)
    with pytest.raises(TypeError):
        lskit.build(lskit.sphere(1))
    with pytest.raises(lskit.InputError):
        lskit.build(SPHERE, voxel_size=-1)


def test_file_errors(tmp_path, ball):
    with pytest.raises(lskit.InputFileError) as e:
        lskit.build(str(tmp_path / "missing.json"))
    assert e.value.path == str(tmp_path / "missing.json")
    assert isinstance(e.value, lskit.IoError)
    with pytest.raises(lskit.InputFileError):
        lskit.read(str(tmp_path / "missing.vdb"))
    with pytest.raises(lskit.IoError):
        ball.write(str(tmp_path / "no" / "such" / "dir.vdb"))
    (tmp_path / "notvdb.vdb").write_text("hello")
    with pytest.raises(lskit.BadFileError):
        lskit.read(str(tmp_path / "notvdb.vdb"))
    # An existing output is kept when a write fails.
    keep = tmp_path / "keep.vdb"
    keep.write_bytes(b"old")
    with pytest.raises(lskit.InputError):
        ball.write(str(keep), codec="lzma")
    assert keep.read_bytes() == b"old"


def test_read_and_pyopenvdb(tmp_path, ball):
    vdb = pytest.importorskip("pyopenvdb")
    path = str(tmp_path / "ball.vdb")
    ball.write(path, grids=["mean_curvature"])
    g = vdb.read(path, "ball")
    assert g.activeVoxelCount() == ball.active_voxel_count
    acc = g.getConstAccessor()
    ijk, values = ball.active_voxels()
    for k in range(0, len(ijk), 997):
        assert acc.getValue(tuple(int(c) for c in ijk[k])) == values[k]
    assert vdb.read(path, "mean_curvature").activeVoxelCount() > 0
    # lskit reads pyopenvdb's files.
    s = vdb.createLevelSetSphere(radius=1.0, center=(0, 0, 0), voxelSize=0.1, halfWidth=3)
    s.name = "pysphere"
    vdb.write(str(tmp_path / "py.vdb"), grids=[s])
    r = lskit.read(str(tmp_path / "py.vdb"))
    assert r.name == "pysphere" and r.active_voxel_count == s.activeVoxelCount()
    assert r.mesh().vertices.shape[0] > 0
    back = lskit.read(path)
    assert back.name == "ball" and back.active_voxel_count == ball.active_voxel_count
    assert set(lskit.read_all(path)) == {"ball", "mean_curvature"}
    assert lskit.read(path, grid="mean_curvature").grid_class == "unknown"
    with pytest.raises(lskit.BadFileError, match="no grid named"):
        lskit.read(path, grid="nope")


def test_accuracy_report_as_data():
    r = lskit.accuracy(levels=2, coarsest=0.125, surfaces=["sphere"], operators=["central2"])
    assert r["settings"]["surfaces"] == ["sphere"]
    (series,) = r["series"]
    assert series["operator"] == "central2" and len(series["levels"]) == 2
    errs = [lvl["errors"]["mean_curvature"]["max"] for lvl in series["levels"]]
    assert errs[1] < errs[0]  # converges
    with pytest.raises(lskit.InputError):
        lskit.accuracy(surfaces=["blob"])


def test_accuracy_sections_can_be_skipped():
    # As `lskit accuracy --no-level-set-ops --no-warps`: the two sections are empty, the rest is there.
    r = lskit.accuracy(levels=1, surfaces=["sphere"], operators=["central2"], level_set_ops=False, warps=False)
    assert r["level_set_ops"] == [] and r["warps"] == []
    assert len(r["series"]) == 1
    # The warped section alone, at the coarsest voxel it allows: its three shapes.
    r = lskit.accuracy(levels=1, surfaces=["sphere"], operators=["central2"], level_set_ops=False, warp_voxel=0.05)
    assert r["level_set_ops"] == [] and len(r["warps"]) == 3
    with pytest.raises(lskit.InputError):
        lskit.accuracy(levels=1, surfaces=["sphere"], warps=True, warp_voxel=0.06)


INTERRUPT = r"""
import sys, time, lskit
scene = {"lskit": 1, "voxel_size": 0.003, "half_width": 3,
         "shape": {"type": "union", "blend": 0.01, "children": [
             {"type": "torus", "major_radius": 1, "minor_radius": 0.3},
             {"type": "sphere", "radius": 0.8, "center": [1, 0, 0]}]}}
print("ready", flush=True)
try:
    lskit.build(scene)
    print("finished", flush=True)
except KeyboardInterrupt:
    print("interrupted %.3f" % time.monotonic(), flush=True)
"""


def test_ctrl_c_raises_keyboard_interrupt_within_a_second():
    env = dict(os.environ)
    p = subprocess.Popen([sys.executable, "-c", INTERRUPT], stdout=subprocess.PIPE, text=True, env=env)
    assert p.stdout.readline().strip() == "ready"
    time.sleep(1.0)  # well inside the build (tens of seconds at this voxel size)
    sent = time.monotonic()
    p.send_signal(signal.SIGINT)
    out, _ = p.communicate(timeout=30)
    assert p.returncode == 0, out
    word, t = out.split()
    assert word == "interrupted"
    assert float(t) - sent < 1.0, "KeyboardInterrupt %.2f s after SIGINT" % (float(t) - sent)
