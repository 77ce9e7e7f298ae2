# SPDX-License-Identifier: Apache-2.0
"""Headless check of tools/blender/lskit_blender.py, run by ctest as

    blender --background --factory-startup --python-exit-code 1 --python import_check.py -- \
        ADDON.py LSKIT_PROGRAM OUT_DIR SCENE.json BAD_SCENE.json

Registers the add-on (as the Install button would, from its file), sets the lskit program in its
preferences, imports SCENE through bpy.ops.import_scene.lskit and checks that the evaluated surface
mesh's world bounds match the scene's analytic bounds (two unit spheres at x = ±0.5: [-1.5, 1.5] x
[-1, 1] x [-1, 1]) within one voxel; with the mean-curvature mesh, that it has vertex colours.
Then that a bad scene is a Blender error report carrying lskit's message. Any failure raises, and
--python-exit-code makes Blender exit 1.
"""

import json
import os
import sys

import bpy

argv = sys.argv[sys.argv.index("--") + 1:]
addon_path, lskit_program, out_dir, scene_path, bad_scene = argv

bpy.ops.preferences.addon_install(filepath=addon_path, overwrite=True)
bpy.ops.preferences.addon_enable(module="lskit_blender")
bpy.context.preferences.addons["lskit_blender"].preferences.executable = lskit_program
assert hasattr(bpy.ops.import_scene, "lskit"), "the operator is not registered"
# The File > Import menu entry.
import lskit_blender  # noqa: E402  (installed by addon_install)

assert lskit_blender.menu_func_import in getattr(bpy.types.TOPBAR_MT_file_import.draw, "_draw_funcs", []), \
    "no File > Import entry"

scene = json.load(open(scene_path))
voxel = scene["voxel_size"]
expected = ((-1.5, -1.0, -1.0), (1.5, 1.0, 1.0))

result = bpy.ops.import_scene.lskit(filepath=scene_path, output_dir=out_dir, mean_curvature_mesh=True)
assert result == {"FINISHED"}, result
stem = os.path.splitext(os.path.basename(scene_path))[0]
vol = bpy.data.objects[stem]
surf = bpy.data.objects[stem + "_surface"]
assert vol.type == "VOLUME" and surf.type == "MESH"
mod = surf.modifiers["Volume to Mesh"]
assert mod.object == vol and mod.grid_name == scene["name"] and mod.threshold == 0.0
grids = vol.data.grids
grids.load()
assert scene["name"] in [g.name for g in grids], [g.name for g in grids]

depsgraph = bpy.context.evaluated_depsgraph_get()
mesh = surf.evaluated_get(depsgraph).to_mesh()
assert len(mesh.vertices) > 1000, len(mesh.vertices)
lo = [min(v.co[i] for v in mesh.vertices) for i in range(3)]
hi = [max(v.co[i] for v in mesh.vertices) for i in range(3)]
for i in range(3):
    assert abs(lo[i] - expected[0][i]) <= voxel, ("min", i, lo[i], expected[0][i], voxel)
    assert abs(hi[i] - expected[1][i]) <= voxel, ("max", i, hi[i], expected[1][i], voxel)
print("lskit_blender: surface bounds %s - %s (scene %s - %s, voxel %g)" % (lo, hi, expected[0], expected[1], voxel))

colored = bpy.data.objects.get(stem + "_mean_curvature")
assert colored is not None, "the mean-curvature mesh was not imported"
attrs = colored.data.color_attributes if hasattr(colored.data, "color_attributes") else colored.data.vertex_colors
assert len(attrs) > 0, "the mean-curvature mesh has no colours"

try:
    bpy.ops.import_scene.lskit(filepath=bad_scene, output_dir=out_dir)
except RuntimeError as e:
    msg = str(e)
else:
    raise AssertionError("a bad scene was imported")
assert "lskit: " in msg and "/shape" in msg and "must be > 0" in msg, msg
print("lskit_blender: error report: " + msg.strip())
print("lskit_blender: OK")
