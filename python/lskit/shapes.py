# SPDX-License-Identifier: Apache-2.0
"""Scenes as Python objects: every node of the scene format (docs/scene-format.md) as a Shape.

A Shape is a thin wrapper around the JSON dict of one scene node; nothing is computed here. The
C++ library parses the dict (lskit.build) exactly as it parses a scene file, so a scene written
in Python and the same scene written as JSON build the same grid, bit for bit.

    import lskit
    s = (lskit.sphere(1) & lskit.box(1.5, rounding=0.1)) - lskit.cylinder(0.5, 3)
    grid = lskit.build(s.scene(voxel_size=0.02))

Node types are declared in one table (_NODES below): a new node of the format is one line there
(its JSON type, its kind and its parameter names in positional order).
"""

import copy
import json
import math

from .profiles import Profile
from .profiles import csg as _profile_csg

__all__ = ["Shape", "node", "union", "intersection", "difference"]


def _vec(v, n, what):
    """A list of n floats from a number (repeated) or a sequence of n numbers."""
    if isinstance(v, (int, float)):
        return [float(v)] * n
    out = [float(x) for x in v]
    if len(out) != n:
        raise ValueError("%s: expected %d numbers, got %d" % (what, n, len(out)))
    return out


def _plain(value):
    """JSON-ready copies of parameter values (tuples and numpy arrays become lists)."""
    if isinstance(value, Shape):
        return value.to_dict()
    if hasattr(value, "tolist"):  # numpy arrays and scalars
        return value.tolist()
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def _matmul(a, b):
    return [[sum(a[i][k] * b[k][j] for k in range(4)) for j in range(4)] for i in range(4)]


def _rotation_matrix(deg):
    """R = Rz * Ry * Rx (degrees about the fixed x, then y, then z axes), as the scene format."""
    rx, ry, rz = (math.radians(a) for a in deg)
    cx, sx, cy, sy, cz, sz = math.cos(rx), math.sin(rx), math.cos(ry), math.sin(ry), math.cos(rz), math.sin(rz)
    x = [[1, 0, 0, 0], [0, cx, -sx, 0], [0, sx, cx, 0], [0, 0, 0, 1]]
    y = [[cy, 0, sy, 0], [0, 1, 0, 0], [-sy, 0, cy, 0], [0, 0, 0, 1]]
    z = [[cz, -sz, 0, 0], [sz, cz, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]
    return _matmul(z, _matmul(y, x))


def _transform_matrix(t):
    """The 4x4 row-major matrix of a scene transform object (TRS or matrix form)."""
    if "matrix" in t:
        return [list(map(float, row)) for row in t["matrix"]]
    s = _vec(t.get("scale", 1.0), 3, "scale")
    m = [[s[0], 0, 0, 0], [0, s[1], 0, 0], [0, 0, s[2], 0], [0, 0, 0, 1]]
    if "rotate" in t:
        m = _matmul(_rotation_matrix(t["rotate"]), m)
    if "translate" in t:
        tr = t["translate"]
        m = _matmul([[1, 0, 0, tr[0]], [0, 1, 0, tr[1]], [0, 0, 1, tr[2]], [0, 0, 0, 1]], m)
    return m


# The TRS keys in the order the format applies them (scale, then rotate, then translate).
_TRS_ORDER = ["scale", "rotate", "translate"]


class Shape:
    """One node of a scene: `to_dict()` is its JSON object.

    Operators: `a | b` union, `a & b` intersection, `a - b` difference (sharp; see union() etc. for
    smooth blends). Placement: .translate, .rotate, .scale, .transform return a new Shape placed in
    its parent's coordinates (applied after any placement it already has), as the node's
    "transform": the TRS form while the steps come in the format's order (scale, rotate,
    translate, each once), a 4x4 "matrix" otherwise.
    """

    def __init__(self, d):
        if not isinstance(d, dict) or "type" not in d:
            raise TypeError("a Shape wraps a scene node dict with a \"type\"")
        self._d = d

    # ---- the node ----
    @property
    def type(self):
        return self._d["type"]

    def to_dict(self):
        """A deep copy of the node's JSON object."""
        return copy.deepcopy(self._d)

    def to_json(self, **kw):
        return json.dumps(self._d, **kw)

    def __repr__(self):
        return "lskit.Shape(%s)" % json.dumps(self._d)

    def __eq__(self, other):
        return isinstance(other, Shape) and self._d == other._d

    __hash__ = None

    # ---- CSG ----
    def __or__(self, other):
        return union(self, other)

    def __and__(self, other):
        return intersection(self, other)

    def __sub__(self, other):
        return difference(self, other)

    # ---- placement ----
    def _placed(self, key, value):
        d = self.to_dict()
        t = d.get("transform")
        if t is None:
            d["transform"] = {key: value}
            return Shape(d)
        if key != "matrix" and "matrix" not in t and key not in t and all(
            _TRS_ORDER.index(k) < _TRS_ORDER.index(key) for k in t
        ):
            t[key] = value  # still scale → rotate → translate
            return Shape(d)
        step = _transform_matrix({key: value} if key != "matrix" else {"matrix": value})
        d["transform"] = {"matrix": _matmul(step, _transform_matrix(t))}
        return Shape(d)

    def translate(self, v):
        """Moved by v = [x, y, z] (world units)."""
        return self._placed("translate", _vec(v, 3, "translate"))

    def rotate(self, degrees_xyz):
        """Rotated by [rx, ry, rz] degrees about the fixed x, then y, then z axes (right-handed)."""
        return self._placed("rotate", _vec(degrees_xyz, 3, "rotate"))

    def scale(self, s):
        """Scaled by s (a number, uniform: distances stay exact) or [sx, sy, sz]."""
        s = _vec(s, 3, "scale")
        return self._placed("scale", s[0] if s[0] == s[1] == s[2] else s)

    def transform(self, matrix4x4):
        """Placed by a 4x4 row-major affine matrix (last row [0, 0, 0, 1]): p' = M [p, 1]."""
        m = [_vec(row, 4, "matrix row") for row in _plain(matrix4x4)]
        if len(m) != 4:
            raise ValueError("transform: expected a 4x4 matrix, got %d rows" % len(m))
        return self._placed("matrix", m)

    # ---- level-set operations (one line each in _NODES; methods for chaining) ----
    def offset(self, distance):
        return node("offset", distance=distance, child=self)

    def shell(self, thickness):
        return node("shell", thickness=thickness, child=self)

    def open(self, radius):
        return node("open", radius=radius, child=self)

    def close(self, radius):
        return node("close", radius=radius, child=self)

    def smooth(self, filter="mean", iterations=None, width=None):
        return node("smooth", filter=filter, iterations=iterations, width=width, child=self)

    # ---- the scene ----
    def scene(self, voxel_size, half_width=3, name="surface", domain=None):
        """The whole scene as a dict (format version 1) that validates against
        data/scene.schema.json. domain: None, {"min": [...], "max": [...]} or ((x0, y0, z0), (x1, y1, z1))."""
        s = {"lskit": 1, "voxel_size": float(voxel_size), "half_width": half_width, "name": name}
        if domain is not None:
            if isinstance(domain, dict):
                s["domain"] = {"min": _vec(domain["min"], 3, "domain min"), "max": _vec(domain["max"], 3, "domain max")}
            else:
                lo, hi = domain
                s["domain"] = {"min": _vec(lo, 3, "domain min"), "max": _vec(hi, 3, "domain max")}
        s["shape"] = self.to_dict()
        return s


def node(type, **params):
    """Any scene node by its JSON type and parameters (None values are left out): the generic
    constructor the named ones below are made from."""
    d = {"type": type}
    for k, v in params.items():
        if v is not None:
            d[k] = _plain(v)
    return Shape(d)


def _csg(type, shapes, blend):
    if len(shapes) == 1 and not isinstance(shapes[0], (Shape, Profile)):
        shapes = tuple(shapes[0])  # union([a, b, c])
    if shapes and all(isinstance(s, Profile) for s in shapes):
        return _profile_csg(type, shapes, blend)  # 2-D CSG of profiles (profiles.py)
    for s in shapes:
        if not isinstance(s, Shape):
            raise TypeError("%s: expected lskit shapes, got %r" % (type, s))
    if len(shapes) < 2:
        raise ValueError("%s needs at least 2 shapes, got %d" % (type, len(shapes)))
    # a | b | c: flatten sharp chains of the same operation into one node (same result, one node;
    # a difference only flattens its first child: (a - b) - c = a - (b ∪ c)).
    children = []
    for i, s in enumerate(shapes):
        d = s._d
        flat = (blend is None and d.get("type") == type and "blend" not in d and "transform" not in d
                and (type != "difference" or i == 0))
        children.extend(copy.deepcopy(d["children"]) if flat else [s.to_dict()])
    return node(type, children=children, blend=blend)


def union(*shapes, blend=None):
    """Union of two or more shapes; blend=k > 0 (world units) for a smooth union."""
    return _csg("union", shapes, blend)


def intersection(*shapes, blend=None):
    """Intersection of two or more shapes; blend=k > 0 for a smooth intersection."""
    return _csg("intersection", shapes, blend)


def difference(*shapes, blend=None):
    """The first shape minus all the others; blend=k > 0 for a smooth difference."""
    return _csg("difference", shapes, blend)


# ---- the node table: JSON type, kind, parameter names in positional order ----------------------
# kind "leaf": parameters only; "unary": parameters then `child` (a Shape, also as the first
# positional argument); "profile": parameters then `profile` (a 2-D Profile, profiles.py, also as
# the first positional argument). A new node type of the format is one line here.
_NODES = [
    ("sphere", "leaf", ["radius", "center"]),
    ("box", "leaf", ["size", "center", "rounding"]),
    ("torus", "leaf", ["major_radius", "minor_radius"]),
    ("cylinder", "leaf", ["radius", "height"]),
    ("capsule", "leaf", ["a", "b", "radius"]),
    ("cone", "leaf", ["radius", "height"]),
    ("halfspace", "leaf", ["normal", "offset"]),
    ("quadric", "leaf", ["Q"]),
    ("plane", "leaf", ["normal", "offset"]),
    ("elliptic_cylinder", "leaf", ["radii"]),
    ("ellipsoid", "leaf", ["radii"]),
    ("elliptic_cone", "leaf", ["radii"]),
    ("elliptic_paraboloid", "leaf", ["radii"]),
    ("hyperbolic_paraboloid", "leaf", ["radii"]),
    ("hyperboloid", "leaf", ["radii", "sheets"]),
    ("mesh", "leaf", ["file", "unsigned"]),
    ("spheres", "leaf", ["centers", "radius", "radii", "file"]),
    ("offset", "unary", ["distance"]),
    ("shell", "unary", ["thickness"]),
    ("open", "unary", ["radius"]),
    ("close", "unary", ["radius"]),
    ("smooth", "unary", ["filter", "iterations", "width"]),
    ("mirror", "unary", ["axes"]),
    ("repeat", "unary", ["spacing", "count"]),
    ("radial_repeat", "unary", ["count"]),
    ("extrude", "profile", ["height"]),
    ("revolve", "profile", ["offset"]),
    ("twist", "unary", ["angle"]),
    ("bend", "unary", ["radius"]),
    ("taper", "unary", ["rate"]),
    ("elongate", "unary", ["length"]),
]


def _make(type, kind, names):
    def make(*args, **kw):
        args = list(args)
        if kind == "unary":
            if args and isinstance(args[0], Shape):
                kw.setdefault("child", args.pop(0))
            if not isinstance(kw.get("child"), Shape):
                raise TypeError("%s(): needs a child shape" % type)
        if kind == "profile":
            if args and isinstance(args[0], Profile):
                kw.setdefault("profile", args.pop(0))
            if not isinstance(kw.get("profile"), Profile):
                raise TypeError("%s(): needs a 2-D profile (lskit.circle, rectangle, ellipse, polygon)" % type)
            kw["profile"] = kw["profile"].to_dict()
        if len(args) > len(names):
            raise TypeError("%s() takes at most %d positional parameters (%s)" % (type, len(names), ", ".join(names)))
        for n, v in zip(names, args):
            if n in kw:
                raise TypeError("%s(): %s given twice" % (type, n))
            kw[n] = v
        allowed = set(names) | ({"child"} if kind == "unary" else {"profile"} if kind == "profile" else set())
        unknown = sorted(set(kw) - allowed)
        if unknown:
            raise TypeError("%s(): unknown parameter %s (expected %s)" % (type, ", ".join(unknown), ", ".join(sorted(allowed))))
        if type == "box" and isinstance(kw.get("size"), (int, float)):
            kw["size"] = _vec(kw["size"], 3, "size")  # box(1) is the unit cube
        return node(type, **kw)

    make.__name__ = type
    make.__doc__ = "The scene node {\"type\": \"%s\"} with parameters %s (docs/scene-format.md)." % (
        type, ", ".join(names + (["child"] if kind == "unary" else ["profile"] if kind == "profile" else [])))
    return make


for _t, _k, _n in _NODES:
    globals()[_t] = _make(_t, _k, _n)
    __all__.append(_t)
del _t, _k, _n
