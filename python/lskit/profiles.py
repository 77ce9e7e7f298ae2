# SPDX-License-Identifier: Apache-2.0
"""2-D profiles as Python objects: the `profile` tree of the scene format's extrude and revolve
nodes (docs/scene-format.md, "2-D profiles").

A Profile wraps the JSON dict of one profile node, as a Shape does for a 3-D node. The CSG
operators |, &, - and lskit.union / intersection / difference (with blend=k) make 2-D CSG nodes
when every operand is a Profile. Placement (.translate([x, y]), .rotate(degrees), .scale(s)) is a
2-D similarity, stored as the node's "transform" {scale, rotate, translate}: any chain of these
steps composes into that one form, so no extra node is ever needed.

    import lskit
    p = lskit.rectangle([1, 0.4], rounding=0.05) | lskit.circle(0.3).translate([0.5, 0])
    vase = lskit.revolve(p, offset=0.2)
    bar = p.extrude(height=2)
"""

import copy
import json
import math

__all__ = ["Profile", "circle", "rectangle", "ellipse", "polygon"]


def _num(v, what):
    if isinstance(v, bool) or not isinstance(v, (int, float)) and not hasattr(v, "__float__"):
        raise TypeError("%s: expected a number, got %r" % (what, v))
    return float(v)


def _vec2(v, what):
    try:
        items = [float(x) for x in v]
    except TypeError:
        raise TypeError("%s: expected [x, y], got %r" % (what, v)) from None
    if len(items) != 2:
        raise ValueError("%s: expected 2 numbers, got %d" % (what, len(items)))
    return items


def _node(type, **params):
    d = {"type": type}
    for k, v in params.items():
        if v is not None:
            d[k] = v
    return Profile(d)


class Profile:
    """One node of a 2-D profile tree (a thin wrapper around its JSON dict; nothing is computed here)."""

    def __init__(self, d):
        if not isinstance(d, dict) or "type" not in d:
            raise TypeError("a Profile wraps a profile node dict with a \"type\"")
        self._d = d

    @property
    def type(self):
        return self._d["type"]

    def to_dict(self):
        """A deep copy of the node's JSON object."""
        return copy.deepcopy(self._d)

    def __repr__(self):
        return "lskit.Profile(%s)" % json.dumps(self._d)

    def __eq__(self, other):
        return isinstance(other, Profile) and self._d == other._d

    __hash__ = None

    # ---- 2-D CSG (sharp; lskit.union(..., blend=k) for smooth) ----
    def __or__(self, other):
        return csg("union", (self, other), None)

    def __and__(self, other):
        return csg("intersection", (self, other), None)

    def __sub__(self, other):
        return csg("difference", (self, other), None)

    # ---- placement: p' = s R(θ) p + t, composed with any placement the node has ----
    def _similarity(self):
        t = self._d.get("transform", {})
        return float(t.get("scale", 1.0)), float(t.get("rotate", 0.0)), list(t.get("translate", [0.0, 0.0]))

    def _placed(self, s2, deg2, t2):
        s1, deg1, t1 = self._similarity()
        c, sn = math.cos(math.radians(deg2)), math.sin(math.radians(deg2))
        # (s2 R2 · + t2) ∘ (s1 R1 · + t1) = s2 s1 R2 R1 · + (s2 R2 t1 + t2)
        t = [s2 * (c * t1[0] - sn * t1[1]) + t2[0], s2 * (sn * t1[0] + c * t1[1]) + t2[1]]
        transform = {}
        if s1 * s2 != 1.0:
            transform["scale"] = s1 * s2
        if deg1 + deg2 != 0.0:
            transform["rotate"] = deg1 + deg2
        if t != [0.0, 0.0]:
            transform["translate"] = t
        d = self.to_dict()
        d.pop("transform", None)
        if transform:
            d["transform"] = transform
        return Profile(d)

    def translate(self, v):
        """Moved by v = [x, y] (in the profile's plane)."""
        return self._placed(1.0, 0.0, _vec2(v, "translate"))

    def rotate(self, degrees):
        """Rotated counter-clockwise by degrees about the origin of the profile's plane."""
        return self._placed(1.0, _num(degrees, "rotate"), [0.0, 0.0])

    def scale(self, s):
        """Scaled uniformly by s > 0 about the origin (a uniform scale keeps the distance exact)."""
        s = _num(s, "scale")
        if not s > 0:
            raise ValueError("scale: expected a number > 0, got %r" % s)
        return self._placed(s, 0.0, [0.0, 0.0])

    # ---- into 3-D ----
    def extrude(self, height):
        """The 3-D node {"type": "extrude"}: this profile in the x-y plane, z from -height/2 to height/2."""
        from .shapes import extrude
        return extrude(self, height=height)

    def revolve(self, offset=None):
        """The 3-D node {"type": "revolve"}: the (u, v) plane revolved about z, u = r - offset, v = z."""
        from .shapes import revolve
        return revolve(self, offset=offset)


def csg(type, profiles, blend):
    """A 2-D union, intersection or difference (the first minus all others) of two or more profiles."""
    for p in profiles:
        if not isinstance(p, Profile):
            raise TypeError("2-D %s: expected lskit profiles, got %r" % (type, p))
    if len(profiles) < 2:
        raise ValueError("2-D %s needs at least 2 profiles, got %d" % (type, len(profiles)))
    return _node(type, children=[p.to_dict() for p in profiles], blend=None if blend is None else _num(blend, "blend"))


def circle(radius, center=None):
    """Disc of radius about center [x, y] (default the origin)."""
    return _node("circle", radius=_num(radius, "radius"), center=None if center is None else _vec2(center, "center"))


def rectangle(size, center=None, rounding=None):
    """Axis-aligned rectangle of full extents size [w, h] (a number: a square), corners rounded by rounding."""
    if isinstance(size, (int, float)) and not isinstance(size, bool):
        size = [size, size]
    return _node("rectangle", size=_vec2(size, "size"), center=None if center is None else _vec2(center, "center"),
                 rounding=None if rounding is None else _num(rounding, "rounding"))


def ellipse(radii, center=None):
    """Ellipse of semi-axes radii [a, b] about center (exact distance)."""
    return _node("ellipse", radii=_vec2(radii, "radii"), center=None if center is None else _vec2(center, "center"))


def polygon(points):
    """Simple polygon through points [[x, y], ...] (at least 3, either winding)."""
    pts = [_vec2(p, "polygon point") for p in points]
    if len(pts) < 3:
        raise ValueError("polygon needs at least 3 points, got %d" % len(pts))
    return _node("polygon", points=pts)
