# SPDX-License-Identifier: Apache-2.0
"""lskit — exact narrow-band level sets of implicit shapes, from Python.

Scenes are Python objects mirroring the JSON scene format one to one (lskit.shapes); building,
grids, derived grids, meshes, pictures and files are the C++ library (lskit._lskit), the same calls
the `lskit` command line makes. See docs/python.md.

    import lskit
    f = lskit.sphere(1) & lskit.box(1.5, rounding=0.1)
    f -= lskit.cylinder(0.5, 3) | lskit.cylinder(0.5, 3).rotate([90, 0, 0]) | lskit.cylinder(0.5, 3).rotate([0, 90, 0])
    grid = lskit.build(f.scene(voxel_size=0.02))
    grid.write("out.vdb", grids=["mean_curvature"])
"""

from collections import namedtuple

BBox = namedtuple("BBox", ["index", "world"])
BBox.__doc__ = ("Active-voxel bounding box: index = ((i, j, k) min, max) inclusive, "
                "world = ((x, y, z) min, max) of the voxel centres, world units.")

from ._lskit import (  # noqa: E402
    BadFileError,
    Error,
    FontError,
    Grid,
    InputError,
    InputFileError,
    InvalidShape,
    IoError,
    Mesh,
    SceneError,
    __version__,
    accuracy,
    build,
    convert_nanovdb,
    read,
    read_all,
    version,
)
from .shapes import *  # noqa: E402,F401,F403
from .shapes import __all__ as _shape_names  # noqa: E402
from .profiles import *  # noqa: E402,F401,F403
from .profiles import __all__ as _profile_names  # noqa: E402

__all__ = [
    "BBox", "BadFileError", "Error", "FontError", "Grid", "InputError", "InputFileError", "InvalidShape",
    "IoError", "Mesh", "SceneError", "accuracy", "build", "convert_nanovdb", "read", "read_all", "version",
] + list(_shape_names) + list(_profile_names)
