# SPDX-License-Identifier: Apache-2.0
"""`lskit build --nanovdb` and `lskit convert` against NanoVDB's own tools (libnanovdb-tools):
nanovdb_validate passes, nanovdb_print's active voxel counts are vdb_print's; the Python calls
write the same bytes; the error paths. (Values read back with NanoVDB's reader: nanovdb_io_test.cc.)"""

import re
import shutil
import subprocess

import pytest

from conftest import run_cli

try:  # the Python module is optional here: without it, only the CLI is checked
    import lskit
except ImportError:
    lskit = None

pytestmark = pytest.mark.skipif(not shutil.which("nanovdb_print"), reason="libnanovdb-tools is not installed")


def vdb_counts(path):
    """{grid: active voxels} from `vdb_print -l`."""
    out = subprocess.run(["vdb_print", "-l", str(path)], capture_output=True, text=True, check=True).stdout
    names = re.findall(r"^Name: (\S+)", out, re.M)
    counts = [int(c.replace(",", "")) for c in re.findall(r"Number of active voxels:\s+([\d,]+)", out)]
    assert len(names) == len(counts) > 0, out
    return dict(zip(names, counts))


def nvdb_grids(path):
    """[(name, type, active voxels)] from nanovdb_print's table."""
    out = subprocess.run(["nanovdb_print", str(path)], capture_output=True, text=True, check=True).stdout
    rows = []
    for line in out.splitlines():
        f = line.split()
        if f and f[0].isdigit():
            rows.append((f[1], f[2], int(f[-6])))  # ... Scale, # Voxels, "55 x 55 x 55"
    assert rows, out
    return rows


def validated(path):
    out = subprocess.run(["nanovdb_validate", "-v", str(path)], capture_output=True, text=True).stdout
    return re.findall(r'Grid named "([^"]+)": passed', out), "failed" in out


def test_build_nanovdb_counts_match_vdb_print(tmp_path, scenes):
    vdb, nvdb = tmp_path / "s.vdb", tmp_path / "s.nvdb"
    r = run_cli("build", scenes / "spheres_union.json", "-o", vdb, "--grids", "mean_curvature,normal",
                "--fog", "--nanovdb", nvdb)
    assert "NanoVDB %s: 4 grid(s)" % nvdb in r.stdout
    counts = vdb_counts(vdb)
    rows = nvdb_grids(nvdb)
    assert [n for n, _, _ in rows] == ["spheres_union", "mean_curvature", "normal", "density"]
    assert {n: c for n, _, c in rows} == counts
    assert [t for _, t, _ in rows] == ["float", "float", "Vec3f", "float"]
    passed, failed = validated(nvdb)
    assert passed == [n for n, _, _ in rows] and not failed


@pytest.mark.parametrize("flag,type_name", [([], "float"), (["--fp16"], "Float16"), (["--fp8"], "Float8"),
                                             (["--fp4"], "Float4"), (["--fpn", "0.001"], "FloatN")])
def test_convert(tmp_path, scenes, flag, type_name):
    vdb = tmp_path / "s.vdb"
    run_cli("build", scenes / "classic_csg.json", "-o", vdb, "--voxel-size", "0.04", "--grids", "mean_curvature", "-q")
    out = tmp_path / "c.nvdb"
    r = run_cli("convert", vdb, "-o", out, "--grid", "classic_csg", *flag)
    assert "wrote %s" % out in r.stdout
    (row,) = nvdb_grids(out)
    assert row == ("classic_csg", type_name, vdb_counts(vdb)["classic_csg"])
    assert validated(out) == (["classic_csg"], False)
    # Every grid by default.
    run_cli("convert", vdb, "-o", tmp_path / "all.nvdb", "-q")
    assert [n for n, _, _ in nvdb_grids(tmp_path / "all.nvdb")] == ["classic_csg", "mean_curvature"]
    if lskit is None:
        return
    # The Python module writes the same bytes (NanoVDB files have no random parts).
    codec = {"float": "float", "Float16": "fp16", "Float8": "fp8", "Float4": "fp4", "FloatN": "fpn"}[type_name]
    tol = 0.001 if codec == "fpn" else 0.0
    lskit.convert_nanovdb(str(vdb), str(tmp_path / "p.nvdb"), grid="classic_csg", codec=codec, tolerance=tol)
    assert (tmp_path / "p.nvdb").read_bytes() == out.read_bytes()
    lskit.read(str(vdb)).write_nanovdb(str(tmp_path / "g.nvdb"), codec=codec, tolerance=tol)
    assert (tmp_path / "g.nvdb").read_bytes() == out.read_bytes()


def test_convert_errors(tmp_path, scenes):
    vdb = tmp_path / "s.vdb"
    run_cli("build", scenes / "spheres_union.json", "-o", vdb, "-q")
    out = tmp_path / "x.nvdb"
    for args, words in [
        (["--fp8", "--fp4"], "excludes"),
        (["--fpn", "0"], "--fpn: the tolerance must be a number > 0"),
        (["--grid", "nope"], 'no grid named "nope"'),
    ]:
        r = run_cli("convert", vdb, "-o", out, *args, check=False)
        assert r.returncode == 2 and words in r.stderr, r.stderr
    r = run_cli("convert", vdb, "-o", tmp_path / "x.vdb", check=False)
    assert r.returncode == 2 and ".nvdb" in r.stderr
    r = run_cli("convert", tmp_path / "missing.vdb", "-o", out, check=False)
    assert r.returncode == 2 and "missing.vdb" in r.stderr
    r = run_cli("build", scenes / "spheres_union.json", "-o", tmp_path / "b.vdb", "--nanovdb", tmp_path / "b.vdbx",
                check=False)
    assert r.returncode == 2 and "--nanovdb" in r.stderr
    assert not out.exists() and not (tmp_path / "b.vdb").exists()
    r = run_cli("convert", "--help")
    assert r.returncode == 0 and "--fpn" in r.stdout
