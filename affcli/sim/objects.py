"""Objects the agents act on, built from primitive collision shapes (a cone from a convex mesh).

An object is described by plain data (a dict from the scenario file):
    {"name": ..., "shape": "box"|"cylinder"|"sphere"|"cone"|"cross"|"plate", ...shape parameters (m)...,
     "density": kg/m^3, "friction": μ, "rolling_friction": m, "spinning_friction": m}
`rest_height(obj)` gives the height of its centre when it rests on the table in its default pose, and
`rest_orientation(p, obj, yaw)` the orientation of that pose turned by `yaw` about the vertical. A cylinder
with `"lying": true` rests on its side with its axis along world x (turned by yaw + `yaw_deg`).
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from affcli.errors import ConfigError
from affcli.sim.urdf import cache_dir

# a cross is the non-convex one: two bars of footprint size[0] x thickness and thickness x size[1],
# size[2] high, crossing at their centres (a plus sign seen from above)
SHAPES = ("box", "cylinder", "sphere", "cone", "cross", "plate")
_REQUIRED = {"box": ("size",), "cylinder": ("radius", "length"), "sphere": ("radius",), "cone": ("radius", "height"),
             "cross": ("size", "thickness"), "plate": ("opening", "width", "depth")}


def check_object(obj: dict, where: str | None = None) -> None:
    """ConfigError unless `obj` describes a buildable object: a known shape with exactly that shape's
    size parameters (positive, in metres, < 2 m; a plate's opening narrower than its width), and
    material / pose keys (density, mass, friction, ..., lying only for a cylinder) of the right type
    and range (affcli.sim.scenarios.common.OBJECT_KEYS). Other keys (scenario tags) are the scenario
    schema's business. `where` prefixes the messages (default "object 'NAME' ")."""
    from affcli.sim.scenarios.common import OBJECT_KEYS, check_value

    if not isinstance(obj, dict):
        raise ConfigError(f"{where or 'object '}must be a table, got {obj!r}")
    where = where if where is not None else f"object {obj.get('name')!r} "
    shape = obj.get("shape")
    if shape not in SHAPES:
        raise ConfigError(f"{where}has unknown shape {shape!r} (one of {', '.join(SHAPES)})")
    for key in _REQUIRED[shape]:
        if key not in obj:
            raise ConfigError(f"{where}lacks {key!r}: shape {shape} needs {', '.join(_REQUIRED[shape])}")
    for key in sorted({k for ks in _REQUIRED.values() for k in ks} - set(_REQUIRED[shape])):
        if key in obj:
            raise ConfigError(f"{where}has {key!r}, which a {shape} does not have (it needs {', '.join(_REQUIRED[shape])})")
    for key, spec in OBJECT_KEYS.items():
        if key in obj:
            check_value(obj[key], spec, f"{where}{key}")
    if obj.get("lying", False) and shape != "cylinder":
        raise ConfigError(f"{where}lying = true applies to cylinders only, not a {shape}")
    if shape == "cross" and obj["thickness"] >= min(obj["size"][0], obj["size"][1]):
        raise ConfigError(f"{where}thickness ({obj['thickness']}) must be smaller than its footprint {obj['size'][:2]}")
    if shape == "plate" and obj["opening"] >= obj["width"]:
        raise ConfigError(f"{where}opening ({obj['opening']}) must be smaller than width ({obj['width']})")


def volume(obj: dict) -> float:
    s = obj["shape"]
    if s == "box":
        return float(np.prod(obj["size"]))
    if s == "cylinder":
        return math.pi * obj["radius"] ** 2 * obj["length"]
    if s == "sphere":
        return 4.0 / 3.0 * math.pi * obj["radius"] ** 3
    if s == "cone":
        return math.pi * obj["radius"] ** 2 * obj["height"] / 3.0
    if s == "cross":
        (a, b, h), w = obj["size"], obj["thickness"]
        return (a * w + b * w - w * w) * h
    return 0.0


def _cone_mesh(radius: float, height: float, segments: int = 32) -> Path:
    """A convex cone as an OBJ (apex up, base centred on the origin's z = -height/4, i.e. the origin is
    the centroid, so PyBullet's inertia from the convex hull is about the right point)."""
    path = cache_dir().parent / "mesh" / f"cone_r{radius:.4f}_h{height:.4f}_{segments}.obj"
    if not path.exists():
        path.parent.mkdir(parents=True, exist_ok=True)
        zb = -height / 4.0
        lines = [f"v 0 0 {zb + height:.6f}", f"v 0 0 {zb:.6f}"]
        for k in range(segments):
            a = 2 * math.pi * k / segments
            lines.append(f"v {radius * math.cos(a):.6f} {radius * math.sin(a):.6f} {zb:.6f}")
        for k in range(segments):
            i, j = 3 + k, 3 + (k + 1) % segments
            lines.append(f"f 1 {i} {j}")
            lines.append(f"f 2 {j} {i}")
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text("\n".join(lines) + "\n")
        os.replace(tmp, path)
    return path


def rest_height(obj: dict) -> float:
    """z of the body origin when resting on the table (default orientation)."""
    s = obj["shape"]
    if s in ("box", "cross"):
        return obj["size"][2] / 2.0
    if s == "cylinder":
        return obj["radius"] if obj.get("lying", False) else obj["length"] / 2.0
    if s == "sphere":
        return obj["radius"]
    if s == "cone":
        return obj["height"] / 4.0
    return 0.0  # plate: its origin is on the table


def rest_orientation(p, obj: dict, yaw: float = 0.0) -> tuple[float, ...]:
    """Quaternion of the object resting on the table, turned by `yaw` (rad) plus the object's own
    `yaw_deg` about the vertical. PyBullet's cylinder axis is its local z: a lying cylinder is first
    tipped by 90° about y so that the axis lies along world x."""
    lying = obj["shape"] == "cylinder" and obj.get("lying", False)
    return p.getQuaternionFromEuler([0.0, math.pi / 2 if lying else 0.0, yaw + math.radians(obj.get("yaw_deg", 0.0))])


def extent_along(p, obj: dict, quat, d) -> float:
    """How far the object reaches from its origin along the unit vector d (world frame), at
    orientation `quat`: the support function of its shape (exact, unlike a bounding box)."""
    R = np.array(p.getMatrixFromQuaternion(quat)).reshape(3, 3)
    u = R.T @ np.asarray(d, dtype=float)  # d in the object's frame
    s = obj["shape"]
    if s in ("box", "cross"):
        return float(max(np.dot(np.abs(u), np.asarray(half) / 2.0) for half in _boxes_of(obj)))
    if s == "sphere":
        return float(obj["radius"])
    if s == "cylinder":
        return float(abs(u[2]) * obj["length"] / 2.0 + obj["radius"] * math.sqrt(max(0.0, 1.0 - u[2] ** 2)))
    if s == "cone":  # apex at +3h/4, base disc at -h/4 (see _cone_mesh)
        h, r = obj["height"], obj["radius"]
        return float(max(u[2] * 0.75 * h, -u[2] * 0.25 * h + r * math.sqrt(max(0.0, 1.0 - u[2] ** 2))))
    return obj["width"] / 2.0 * float(np.abs(u[:2]).max())  # plate: the square's half side


def _boxes_of(obj: dict) -> list[list[float]]:
    """Full extents of the boxes a box or a cross is made of (all centred on the object's origin)."""
    if obj["shape"] == "box":
        return [list(obj["size"])]
    (a, b, h), w = obj["size"], obj["thickness"]
    return [[a, w, h], [w, b, h]]


def create_object(world, obj: dict, pos, quat=(0, 0, 0, 1)) -> int:
    """Create the object's body at `pos`/`quat` (the full orientation, e.g. from rest_orientation) and
    return its id."""
    p, cid = world.p, world.cid
    check_object(obj)
    s = obj["shape"]
    color = obj.get("color", [0.2, 0.4, 0.8, 1.0])
    if s == "plate":
        return _create_plate(world, obj, pos)
    if s == "box":
        he = [v / 2.0 for v in obj["size"]]
        col = p.createCollisionShape(p.GEOM_BOX, halfExtents=he, physicsClientId=cid)
        vis = p.createVisualShape(p.GEOM_BOX, halfExtents=he, rgbaColor=color, physicsClientId=cid)
    elif s == "cross":  # its two bars as one compound shape: non-convex without a mesh
        he = [[v / 2.0 for v in size] for size in _boxes_of(obj)]
        col = p.createCollisionShapeArray([p.GEOM_BOX] * 2, halfExtents=he, physicsClientId=cid)
        vis = p.createVisualShapeArray([p.GEOM_BOX] * 2, halfExtents=he, physicsClientId=cid)
    elif s == "cylinder":
        col = p.createCollisionShape(p.GEOM_CYLINDER, radius=obj["radius"], height=obj["length"], physicsClientId=cid)
        vis = p.createVisualShape(p.GEOM_CYLINDER, radius=obj["radius"], length=obj["length"], rgbaColor=color, physicsClientId=cid)
    elif s == "sphere":
        col = p.createCollisionShape(p.GEOM_SPHERE, radius=obj["radius"], physicsClientId=cid)
        vis = p.createVisualShape(p.GEOM_SPHERE, radius=obj["radius"], rgbaColor=color, physicsClientId=cid)
    else:  # cone
        mesh = str(_cone_mesh(obj["radius"], obj["height"]))
        col = p.createCollisionShape(p.GEOM_MESH, fileName=mesh, physicsClientId=cid)
        vis = p.createVisualShape(p.GEOM_MESH, fileName=mesh, rgbaColor=color, physicsClientId=cid)
    mass = obj.get("mass", obj.get("density", 400.0) * volume(obj))
    body = p.createMultiBody(mass, col, vis, list(pos), list(quat), physicsClientId=cid)
    if s == "cross":  # a visual shape array takes no colour
        p.changeVisualShape(body, -1, rgbaColor=color, physicsClientId=cid)
    p.changeDynamics(
        body, -1,
        lateralFriction=obj.get("friction", 0.8),
        rollingFriction=obj.get("rolling_friction", 0.0),
        spinningFriction=obj.get("spinning_friction", 0.0),
        physicsClientId=cid,
    )
    return body


def _create_plate(world, obj: dict, pos) -> int:
    """A static square plate of side `width` standing on the table, `depth` high, with a square well of
    side `opening` through it: the well's floor is the table top (pos.z), the plate's top is pos.z + depth."""
    p, cid = world.p, world.cid
    w, o, depth = obj["width"], obj["opening"], obj["depth"]
    if o >= w:
        raise ConfigError(f"object {obj.get('name')!r}: opening {o} must be smaller than width {w}")
    side = (w - o) / 2.0
    he_z = depth / 2.0
    # four walls around the opening, each spanning the full depth, plus a floor slab under the well
    boxes = [
        ([w / 2, side / 2, he_z], [0, (o + side) / 2, he_z]),
        ([w / 2, side / 2, he_z], [0, -(o + side) / 2, he_z]),
        ([side / 2, o / 2, he_z], [(o + side) / 2, 0, he_z]),
        ([side / 2, o / 2, he_z], [-(o + side) / 2, 0, he_z]),
    ]
    color = obj.get("color", [0.7, 0.7, 0.7, 1.0])
    cols = [p.createCollisionShape(p.GEOM_BOX, halfExtents=he, collisionFramePosition=c, physicsClientId=cid) for he, c in boxes]
    viss = [p.createVisualShape(p.GEOM_BOX, halfExtents=he, visualFramePosition=c, rgbaColor=color, physicsClientId=cid) for he, c in boxes]
    body = p.createMultiBody(
        0, cols[0], viss[0], list(pos),
        linkMasses=[0] * 3, linkCollisionShapeIndices=cols[1:], linkVisualShapeIndices=viss[1:],
        linkPositions=[[0, 0, 0]] * 3, linkOrientations=[[0, 0, 0, 1]] * 3,
        linkInertialFramePositions=[[0, 0, 0]] * 3, linkInertialFrameOrientations=[[0, 0, 0, 1]] * 3,
        linkParentIndices=[0] * 3, linkJointTypes=[p.JOINT_FIXED] * 3, linkJointAxis=[[0, 0, 1]] * 3,
        physicsClientId=cid,
    )
    for link in range(-1, 3):
        p.changeDynamics(body, link, lateralFriction=obj.get("friction", 0.4), physicsClientId=cid)
    return body
