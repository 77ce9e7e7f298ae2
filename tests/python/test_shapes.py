# SPDX-License-Identifier: Apache-2.0
"""lskit's scene objects: every node type, the CSG operators, transforms, and the scene dict
against data/scene.schema.json."""

import json
import math

import pytest
from jsonschema import Draft202012Validator

import lskit


def validate(schema, scene):
    errors = sorted(Draft202012Validator(schema).iter_errors(scene), key=lambda e: list(e.path))
    assert not errors, "\n".join("%s: %s" % ("/".join(map(str, e.path)), e.message) for e in errors)


def every_node():
    """One of each node type of the format, through its Python constructor."""
    s = lskit.sphere(0.5)
    return [
        lskit.sphere(1, center=[0, 0, 1]),
        lskit.box([1, 2, 3], rounding=0.1),
        lskit.box(1),
        lskit.torus(1, 0.25),
        lskit.cylinder(radius=0.5, height=2),
        lskit.capsule([0, 0, 0], [1, 0, 0], 0.2),
        lskit.cone(0.5, 1),
        lskit.halfspace([0, 0, 1], offset=0.5),
        lskit.quadric([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, -1]]),
        lskit.plane([1, 0, 0]),
        lskit.elliptic_cylinder([1, 0.5]),
        lskit.ellipsoid([1, 0.5, 0.25]),
        lskit.elliptic_cone([1, 1, 1]),
        lskit.elliptic_paraboloid([1, 1]),
        lskit.hyperbolic_paraboloid([1, 1]),
        lskit.hyperboloid([1, 1, 1], sheets=2),
        lskit.mesh("part.obj", unsigned=True),
        lskit.spheres(centers=[[0, 0, 0], [1, 0, 0]], radius=0.5),
        lskit.offset(s, 0.1),
        lskit.shell(s, thickness=0.05),
        lskit.open(s, 0.1),
        lskit.close(s, 0.1),
        lskit.smooth(s, "gaussian", iterations=2, width=1),
        s | lskit.box(1),
        s & lskit.box(1),
        s - lskit.box(1),
        lskit.union(s, lskit.box(1), lskit.torus(1, 0.2), blend=0.1),
        lskit.intersection(s, lskit.box(1), blend=0.05),
        lskit.difference(s, lskit.box(1), blend=0.05),
        s.offset(-0.1).shell(0.02).open(0.01).close(0.01).smooth("mean"),
        lskit.mirror(s.translate([1, 0, 0]), "xy"),
        lskit.repeat(s, spacing=[2, 2, 2], count=[3, 1, 2]),
        lskit.radial_repeat(s.translate([2, 0, 0]), 6),
        lskit.twist(lskit.box([0.5, 0.3, 2]), 45),
        lskit.bend(lskit.box([2, 0.2, 0.2]), radius=1),
        lskit.taper(lskit.cylinder(0.5, 1), rate=-0.5),
        lskit.elongate(s, [1, 0, 0.5]),
        lskit.extrude(lskit.circle(0.5, center=[0.1, 0]), height=1),
        lskit.rectangle([1, 0.5], rounding=0.1).rotate(30).translate([0.2, 0]).extrude(0.3),
        lskit.revolve(lskit.ellipse([0.3, 0.2]), offset=1),
        lskit.revolve(lskit.polygon([[0, 0], [1, 0], [0, 1]]).scale(0.5), offset=0.5),
        lskit.extrude(lskit.circle(1) | lskit.rectangle(1).translate([1, 0]), height=1),
        lskit.extrude(lskit.circle(1) & lskit.rectangle(1.5), height=1),
        lskit.extrude(lskit.circle(1) - lskit.circle(0.5), height=1),
        lskit.extrude(lskit.union(lskit.circle(1), lskit.circle(1, center=[1, 0]), blend=0.2), height=1),
    ]


@pytest.mark.parametrize("shape", every_node(), ids=lambda s: s.type)
def test_every_node_validates(schema, shape):
    domain = ((-3, -3, -3), (3, 3, 3))
    scene = shape.scene(voxel_size=0.05, domain=domain)
    validate(schema, scene)
    assert scene["lskit"] == 1 and scene["voxel_size"] == 0.05 and scene["half_width"] == 3
    assert scene["name"] == "surface"
    assert scene["domain"] == {"min": [-3.0, -3.0, -3.0], "max": [3.0, 3.0, 3.0]}
    assert scene["shape"] == shape.to_dict()


def test_node_types_are_the_schemas(schema):
    """Every node type the schema defines has a constructor (a new node type needs one line)."""
    defs = [(k, v["properties"]["type"]["const"]) for k, v in schema["$defs"].items()
            if "properties" in v and "const" in v["properties"].get("type", {})]
    node_types = [t for k, t in defs if not k.startswith("profile_")]
    profile_types = [t for k, t in defs if k.startswith("profile_")]
    assert len(node_types) >= 30 and len(profile_types) >= 7
    for t in node_types + profile_types:  # the 2-D CSG types are lskit.union etc. on profiles
        assert callable(getattr(lskit, t)), t
        assert getattr(lskit, t).__name__ == t


def test_parameters_and_errors():
    assert lskit.sphere(1).to_dict() == {"type": "sphere", "radius": 1}
    assert lskit.sphere(radius=2, center=(1, 2, 3)).to_dict() == {"type": "sphere", "radius": 2, "center": [1, 2, 3]}
    assert lskit.box(2).to_dict()["size"] == [2.0, 2.0, 2.0]
    with pytest.raises(TypeError, match="unknown parameter radios"):
        lskit.sphere(radios=1)
    with pytest.raises(TypeError, match="at most 2 positional"):
        lskit.sphere(1, [0, 0, 0], 3)
    with pytest.raises(TypeError, match="needs a child"):
        lskit.offset(distance=0.1)
    with pytest.raises(ValueError, match="at least 2"):
        lskit.union(lskit.sphere(1))
    with pytest.raises(TypeError):
        lskit.sphere(1) | 3
    numpy = pytest.importorskip("numpy")
    assert lskit.sphere(numpy.float64(1), center=numpy.zeros(3)).to_dict() == {
        "type": "sphere", "radius": 1.0, "center": [0.0, 0.0, 0.0]}
    # The generic constructor, for node types added later.
    assert lskit.node("twist", rate=1.0, child=lskit.sphere(1)).to_dict() == {
        "type": "twist", "rate": 1.0, "child": {"type": "sphere", "radius": 1}}


def test_profiles():
    c = lskit.circle(1)
    assert c.to_dict() == {"type": "circle", "radius": 1.0}
    # Placement steps compose into one 2-D similarity (scale, rotate, translate).
    p = c.translate([1, 0]).rotate(90).scale(2)
    t = p.to_dict()["transform"]
    assert t["scale"] == 2 and t["rotate"] == 90
    assert t["translate"] == pytest.approx([0, 2], abs=1e-12)
    assert lskit.circle(1).rotate(30).rotate(-30).to_dict() == c.to_dict()
    u = lskit.union(c, lskit.rectangle(1), blend=0.1).to_dict()
    assert u["type"] == "union" and u["blend"] == 0.1 and u["children"][1]["type"] == "rectangle"
    with pytest.raises(TypeError, match="expected lskit"):
        c | lskit.sphere(1)
    with pytest.raises(ValueError, match="at least 3"):
        lskit.polygon([[0, 0], [1, 0]])
    with pytest.raises(TypeError, match="needs a 2-D profile"):
        lskit.extrude(lskit.sphere(1), height=1)
    assert lskit.extrude(c, 2).to_dict() == {"type": "extrude", "height": 2, "profile": {"type": "circle", "radius": 1.0}}


def test_operators_flatten_sharp_chains():
    a, b, c = lskit.sphere(1), lskit.box(1), lskit.torus(1, 0.2)
    assert (a | b | c).to_dict() == {"type": "union", "children": [a.to_dict(), b.to_dict(), c.to_dict()]}
    assert (a - b - c).to_dict() == {"type": "difference", "children": [a.to_dict(), b.to_dict(), c.to_dict()]}
    # a - (b - c) keeps its grouping; blended unions are not merged into sharp ones.
    assert (a - (b - c)).to_dict()["children"][1]["type"] == "difference"
    u = lskit.union(a, b, blend=0.1) | c
    assert u.to_dict()["children"][0]["blend"] == 0.1


def test_classic_csg_in_python_is_the_json(scenes):
    cyl = lskit.cylinder(0.45, 2.5)
    shape = (lskit.box(1.5, rounding=0.08) & lskit.sphere(1.0)) - cyl.rotate([0, 90, 0]) - cyl.rotate([90, 0, 0]) - cyl
    assert shape.to_dict() == json.loads((scenes / "classic_csg.json").read_text())["shape"]


def apply(m, p):
    return [sum(m[i][j] * x for j, x in enumerate(list(p) + [1])) for i in range(3)]


def test_transforms():
    s = lskit.sphere(1)
    # In the format's order (scale, rotate, translate) the TRS form is kept.
    t = s.scale(2).rotate([0, 0, 90]).translate([1, 2, 3]).to_dict()["transform"]
    assert t == {"scale": 2.0, "rotate": [0.0, 0.0, 90.0], "translate": [1.0, 2.0, 3.0]}
    assert s.scale([1, 2, 3]).to_dict()["transform"] == {"scale": [1.0, 2.0, 3.0]}
    # Out of order: one matrix, the composition (later steps applied after earlier ones).
    m = s.translate([1, 0, 0]).rotate([0, 0, 90]).to_dict()["transform"]["matrix"]
    # translate then rotate by 90° about z: the origin goes to (1,0,0) then to (0,1,0).
    assert [round(v, 12) for v in apply(m, [0, 0, 0])] == [0, 1, 0]
    assert [round(v, 12) for v in apply(m, [1, 0, 0])] == [0, 2, 0]
    assert m[3] == [0, 0, 0, 1]
    # Rotations compose as R = Rz Ry Rx: rotate([90, 0, 0]) maps y to z.
    r = s.rotate([90, 0, 0]).translate([0, 0, 0]).rotate([0, 0, 0]).to_dict()["transform"]["matrix"]
    assert [round(v, 12) for v in apply(r, [0, 1, 0])] == [0, 0, 1]
    # .transform(matrix) with a matrix on top of TRS.
    M = [[1, 0, 0, 5], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]
    t = s.scale(2).transform(M).to_dict()["transform"]["matrix"]
    assert apply(t, [1, 0, 0]) == [7, 0, 0]
    with pytest.raises(ValueError):
        s.transform([[1, 0, 0], [0, 1, 0]])
    # Shapes are values: placing one returns a new shape.
    assert "transform" not in s.to_dict()


def test_scene_domain_forms(schema):
    hs = lskit.halfspace([0, 0, 1])
    a = hs.scene(0.1, domain={"min": [-1, -1, -1], "max": [1, 1, 1]})
    b = hs.scene(0.1, domain=([-1, -1, -1], [1, 1, 1]))
    assert a == b
    validate(schema, a)
    # The schema requires a domain for an unbounded shape: the dict says so too.
    assert list(Draft202012Validator(schema).iter_errors(hs.scene(0.1)))
