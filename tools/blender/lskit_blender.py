# SPDX-License-Identifier: Apache-2.0
"""Blender add-on: File > Import > lskit scene (.json).

Builds an lskit scene into a narrow-band level set and brings it into Blender as a Volume object,
with a mesh object whose "Volume to Mesh" modifier shows the level set's zero surface, and
optionally lskit's own mesh coloured by mean curvature.

The build runs the `lskit` executable: the one set in the add-on's preferences, else `lskit` on
PATH; when neither exists and Blender's Python can `import lskit` (the Python module), that is used
instead. A build error (a bad scene, a missing mesh file) is shown as a Blender error report with
lskit's own message (file, line:column, JSON pointer). The .vdb (and .ply) files are written to
the folder chosen in the operator (default: a new temporary folder), atomically, by lskit.

Install: Edit > Preferences > Add-ons > Install..., pick this file, tick "Import-Export: lskit
scene importer"; or from a script: bpy.ops.preferences.addon_install(filepath=...) and
addon_enable(module="lskit_blender"). Operator: bpy.ops.import_scene.lskit(filepath=...).
"""

bl_info = {
    "name": "lskit scene importer",
    "author": "lskit",
    "version": (0, 2, 0),
    "blender": (3, 4, 0),
    "location": "File > Import > lskit scene (.json)",
    "description": "Build an lskit JSON scene into an OpenVDB level set and import it as a volume and a mesh",
    "category": "Import-Export",
}

import json
import os
import shutil
import subprocess
import tempfile

import bpy
from bpy.props import BoolProperty, FloatProperty, StringProperty
from bpy_extras.io_utils import ImportHelper


class LskitBuildError(Exception):
    """lskit refused the scene or failed: the message is lskit's."""


def _addon_prefs(context):
    addon = context.preferences.addons.get(__name__)
    return addon.preferences if addon else None


def find_lskit(context):
    """The lskit executable: the add-on preference, else PATH; None when there is none."""
    prefs = _addon_prefs(context)
    if prefs and prefs.executable:
        path = bpy.path.abspath(prefs.executable)
        if not (os.path.isfile(path) and os.access(path, os.X_OK)):
            raise LskitBuildError("the lskit executable set in the add-on's preferences is not a program: " + path)
        return path
    return shutil.which("lskit")


def build_scene(context, scene_path, out_dir, voxel_size=0.0, with_mesh=False):
    """Builds `scene_path` into out_dir/NAME.vdb (with a mean_curvature grid when with_mesh, and
    out_dir/NAME.ply coloured by it). Returns (vdb path, ply path or None, level-set grid name)."""
    try:
        with open(scene_path, "r", encoding="utf-8") as f:
            name = json.load(f).get("name", "surface")
    except (OSError, ValueError, AttributeError):
        name = "surface"  # lskit says what is wrong with the file
    stem = os.path.splitext(os.path.basename(scene_path))[0]
    vdb = os.path.join(out_dir, stem + ".vdb")
    ply = os.path.join(out_dir, stem + ".ply") if with_mesh else None
    exe = find_lskit(context)
    if exe:
        cmd = [exe, "build", scene_path, "-o", vdb, "-q"]
        if voxel_size > 0:
            cmd += ["--voxel-size", repr(voxel_size)]
        if with_mesh:
            cmd += ["--grids", "mean_curvature"]
        r = subprocess.run(cmd, capture_output=True, text=True)
        if r.returncode != 0:
            raise LskitBuildError(_cli_message(r.stderr) or "lskit build failed (exit %d)" % r.returncode)
        if with_mesh:
            cmd = [exe, "mesh", vdb, "-o", ply, "--grid", name, "--color", "mean_curvature", "-q"]
            r = subprocess.run(cmd, capture_output=True, text=True)
            if r.returncode != 0:
                raise LskitBuildError(_cli_message(r.stderr) or "lskit mesh failed (exit %d)" % r.returncode)
        return vdb, ply, name
    try:
        import lskit
    except ImportError:
        raise LskitBuildError("lskit not found: put the lskit program on PATH, set it in the add-on's "
                              "preferences, or make the lskit Python module importable")
    try:
        grid = lskit.build(scene_path, voxel_size=voxel_size if voxel_size > 0 else None)
        grid.write(vdb, grids=["mean_curvature"] if with_mesh else [])
        if with_mesh:
            # The Python module writes the plain mesh; the colours need the CLI's `mesh --color`.
            grid.mesh().write(ply)
    except lskit.Error as e:
        raise LskitBuildError(str(e))
    return vdb, ply, grid.name


def _cli_message(stderr):
    """lskit's error lines without the "lskit: error: " prefix."""
    lines = [ln[len("lskit: error: "):] if ln.startswith("lskit: error: ") else ln
             for ln in stderr.strip().splitlines()]
    return "\n".join(ln for ln in lines if ln)


def import_volume(context, vdb, grid_name, object_name):
    """A Volume object of the .vdb file and a mesh object with a Volume to Mesh modifier on the
    level-set grid (threshold 0: the zero surface). Returns (volume object, mesh object)."""
    volume = bpy.data.volumes.new(object_name)
    volume.filepath = vdb
    volume.grids.load()
    vol_obj = bpy.data.objects.new(object_name, volume)
    context.collection.objects.link(vol_obj)
    mesh_obj = bpy.data.objects.new(object_name + "_surface", bpy.data.meshes.new(object_name + "_surface"))
    context.collection.objects.link(mesh_obj)
    mod = mesh_obj.modifiers.new("Volume to Mesh", "VOLUME_TO_MESH")
    mod.object = vol_obj
    mod.grid_name = grid_name
    mod.threshold = 0.0
    mod.resolution_mode = "GRID"
    vol_obj.hide_set(True)  # the surface is what one looks at; the volume stays selectable
    return vol_obj, mesh_obj


def import_colored_mesh(context, ply, object_name):
    """lskit's mesh (PLY, vertex colours = mean curvature) as an object; None when Blender's PLY
    importer (the bundled io_mesh_ply add-on) is not available."""
    try:
        import addon_utils
        addon_utils.enable("io_mesh_ply", default_set=False)
        before = set(bpy.data.objects)
        bpy.ops.import_mesh.ply(filepath=ply)
    except (AttributeError, RuntimeError, ImportError):
        return None
    new = [o for o in bpy.data.objects if o not in before]
    for o in new:
        o.name = object_name + "_mean_curvature"
    return new[0] if new else None


class LskitPreferences(bpy.types.AddonPreferences):
    bl_idname = __name__

    executable: StringProperty(
        name="lskit executable",
        description="Path of the lskit program (empty: lskit on PATH, else the lskit Python module)",
        subtype="FILE_PATH",
        default="",
    )

    def draw(self, context):
        self.layout.prop(self, "executable")


class IMPORT_SCENE_OT_lskit(bpy.types.Operator, ImportHelper):
    """Build an lskit scene (.json) and import its level set as a volume with a surface mesh"""

    bl_idname = "import_scene.lskit"
    bl_label = "Import lskit scene"
    bl_options = {"REGISTER", "UNDO"}

    filename_ext = ".json"
    filter_glob: StringProperty(default="*.json", options={"HIDDEN"})
    voxel_size: FloatProperty(
        name="Voxel size", description="Override the scene's voxel_size (0: the scene's)", default=0.0, min=0.0,
        precision=4)
    mean_curvature_mesh: BoolProperty(
        name="Mean-curvature mesh", description="Also import lskit's mesh coloured by mean curvature", default=False)
    output_dir: StringProperty(
        name="Output folder", description="Where the .vdb (and .ply) are written (empty: a new temporary folder)",
        subtype="DIR_PATH", default="")

    def execute(self, context):
        scene_path = bpy.path.abspath(self.filepath)
        out_dir = bpy.path.abspath(self.output_dir) if self.output_dir else tempfile.mkdtemp(prefix="lskit-")
        try:
            vdb, ply, grid = build_scene(context, scene_path, out_dir, self.voxel_size, self.mean_curvature_mesh)
        except LskitBuildError as e:
            self.report({"ERROR"}, "lskit: " + str(e))
            return {"CANCELLED"}
        name = os.path.splitext(os.path.basename(scene_path))[0]
        vol_obj, mesh_obj = import_volume(context, vdb, grid, name)
        if ply and import_colored_mesh(context, ply, name) is None:
            self.report({"WARNING"}, "lskit: the PLY importer (io_mesh_ply) is not available; " + ply + " not imported")
        for o in context.selected_objects:
            o.select_set(False)
        mesh_obj.select_set(True)
        context.view_layer.objects.active = mesh_obj
        self.report({"INFO"}, "lskit: imported %s (grid \"%s\")" % (vdb, grid))
        return {"FINISHED"}


def menu_func_import(self, context):
    self.layout.operator(IMPORT_SCENE_OT_lskit.bl_idname, text="lskit scene (.json)")


_classes = (LskitPreferences, IMPORT_SCENE_OT_lskit)


def register():
    for c in _classes:
        bpy.utils.register_class(c)
    bpy.types.TOPBAR_MT_file_import.append(menu_func_import)


def unregister():
    bpy.types.TOPBAR_MT_file_import.remove(menu_func_import)
    for c in reversed(_classes):
        bpy.utils.unregister_class(c)


if __name__ == "__main__":
    register()
