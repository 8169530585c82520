"""Locate robot models and compose arm + gripper (+ tool) into one URDF that PyBullet loads.

Composition happens at run time from the installed packages (example-robot-data, airo-models) and our
own assets: mesh paths are made absolute, visual shapes are dropped (the camera must not see robots, and
loading is ~20x faster without them), and the parts are joined with fixed joints. The composed file is
cached under a content-hash name so parallel workers share it. `chain_urdf` cuts a composed model down
to the chain from its base to one link (the IK model: control.IKSolver).
"""

from __future__ import annotations

import functools
import hashlib
import os
import re
import site
import tempfile
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

from affcli.errors import ConfigError

ASSETS = Path(__file__).parent / "assets"


def _site_dirs() -> list[Path]:
    dirs = [Path(d) for d in site.getsitepackages()]
    user = site.getusersitepackages()
    if isinstance(user, str):
        dirs.append(Path(user))
    return dirs


def resolve_model(ref: str) -> Path:
    """A model reference -> absolute URDF path.

    `erd:ROBOT/urdf/FILE` — example-robot-data (installed through cmeel); `airo:NAME` — airo-models;
    `asset:FILE` — our own models in affcli/sim/assets.
    """
    kind, _, rest = ref.partition(":")
    if kind == "asset":
        path = ASSETS / rest
    elif kind == "erd":
        for d in _site_dirs():
            path = d / "cmeel.prefix/share/example-robot-data/robots" / rest
            if path.exists():
                break
    elif kind == "airo":
        import airo_models

        path = Path(airo_models.get_urdf_path(rest))
    else:
        raise ConfigError(f"unknown model reference {ref!r} (expected erd:, airo: or asset:)")
    if not path.exists():
        raise ConfigError(f"robot model {ref!r} not found at {path}; is the package installed?")
    return path


def _share_root(urdf: Path) -> Path | None:
    for parent in urdf.parents:
        if parent.name == "share" and parent.parent.name == "cmeel.prefix":
            return parent
    return None


def _absolutise(root: ET.Element, urdf: Path) -> None:
    share = _share_root(urdf)
    for mesh in root.iter("mesh"):
        fn = mesh.get("filename", "")
        if fn.startswith("package://"):
            if share is None:
                raise ConfigError(f"{urdf}: package:// mesh outside a cmeel share folder: {fn}")
            mesh.set("filename", str(share / fn[len("package://") :]))
        elif not os.path.isabs(fn):
            mesh.set("filename", str((urdf.parent / fn).resolve()))


def load_tree(ref: str, strip_visual: bool = True) -> ET.Element:
    path = resolve_model(ref)
    text = path.read_text()
    # simulator-specific extensions with an undeclared XML prefix (airo's Robotiq has <drake:...>
    # collision filter groups) make the file invalid XML; PyBullet ignores them anyway
    text = re.sub(r"<(\w+):(\w+)\b[^>]*?/>", "", text)
    text = re.sub(r"<(\w+):(\w+)\b[^>]*>.*?</\1:\2>", "", text, flags=re.S)
    root = ET.fromstring(text)
    _absolutise(root, path)
    # drop gazebo/transmission blocks: PyBullet ignores them, they only bloat the file
    for tag in ("gazebo", "transmission"):
        for el in list(root.findall(tag)):
            root.remove(el)
    if strip_visual:
        for link in root.findall("link"):
            for vis in list(link.findall("visual")):
                link.remove(vis)
    return root


@dataclass(frozen=True)
class Mount:
    """Attach `child` (a model ref) to link `parent_link` of what is composed so far."""

    child: str
    parent_link: str
    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class ExtraLink:
    """A primitive link fixed to `parent_link` (e.g. the rod the UR10 holds in `insert`), or with
    `box=None` a massless frame (e.g. a tool centre point)."""

    name: str
    parent_link: str
    box: tuple[float, float, float] | None  # full sizes, m
    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    mass: float = 0.2
    friction: float = 0.5


@dataclass(frozen=True)
class Composition:
    base: str
    mounts: tuple[Mount, ...] = ()
    extras: tuple[ExtraLink, ...] = field(default_factory=tuple)
    strip_visual: bool = True


def _fixed_joint(name: str, parent: str, child: str, xyz, rpy) -> ET.Element:
    j = ET.Element("joint", name=name, type="fixed")
    ET.SubElement(j, "origin", xyz=" ".join(map(str, xyz)), rpy=" ".join(map(str, rpy)))
    ET.SubElement(j, "parent", link=parent)
    ET.SubElement(j, "child", link=child)
    return j


def _box_link(e: ExtraLink) -> ET.Element:
    link = ET.Element("link", name=e.name)
    if e.box is None:  # a frame: 1 g so PyBullet doesn't assign its 1 kg default
        inertial = ET.SubElement(link, "inertial")
        ET.SubElement(inertial, "mass", value="0.001")
        ET.SubElement(inertial, "inertia", ixx="1e-7", iyy="1e-7", izz="1e-7", ixy="0", ixz="0", iyz="0")
        return link
    sx, sy, sz = e.box
    inertial = ET.SubElement(link, "inertial")
    ET.SubElement(inertial, "mass", value=str(e.mass))
    ET.SubElement(inertial, "origin", xyz="0 0 0", rpy="0 0 0")
    m = e.mass / 12.0
    ET.SubElement(
        inertial, "inertia", ixx=str(m * (sy**2 + sz**2)), iyy=str(m * (sx**2 + sz**2)), izz=str(m * (sx**2 + sy**2)),
        ixy="0", ixz="0", iyz="0",
    )
    for tag in ("collision", "visual"):
        el = ET.SubElement(link, tag)
        ET.SubElement(el, "origin", xyz="0 0 0", rpy="0 0 0")
        geom = ET.SubElement(el, "geometry")
        ET.SubElement(geom, "box", size=f"{sx} {sy} {sz}")
    contact = ET.SubElement(link, "contact")
    ET.SubElement(contact, "lateral_friction", value=str(e.friction))
    return link


def _root_link(tree: ET.Element) -> str:
    children = {j.find("child").get("link") for j in tree.findall("joint")}
    roots = [l.get("name") for l in tree.findall("link") if l.get("name") not in children]
    if len(roots) != 1:
        raise ConfigError(f"model has {len(roots)} root links: {roots}")
    return roots[0]


def compose(comp: Composition) -> ET.Element:
    root = load_tree(comp.base, comp.strip_visual)
    for i, m in enumerate(comp.mounts):
        child = load_tree(m.child, comp.strip_visual)
        child_root = _root_link(child)
        for el in list(child):
            if el.tag in ("link", "joint"):
                root.append(el)
        root.append(_fixed_joint(f"affcli_mount_{i}", m.parent_link, child_root, m.xyz, m.rpy))
    for e in comp.extras:
        root.append(_box_link(e))
        root.append(_fixed_joint(f"affcli_{e.name}_joint", e.parent_link, e.name, e.xyz, (0, 0, 0)))
    return root


def cache_dir() -> Path:
    d = Path(os.environ.get("AFFCLI_CACHE", Path(tempfile.gettempdir()) / f"affcli-cache-{os.getuid()}")) / "urdf"
    d.mkdir(parents=True, exist_ok=True)
    return d


def kinematic_chain(root: ET.Element, tip_link: str) -> ET.Element:
    """The model cut down to the links and joints from its root to `tip_link` (in place): what the
    pose of that link depends on. Every other branch (fingers, a second arm, a head) goes."""
    if tip_link not in {l.get("name") for l in root.findall("link")}:
        raise ConfigError(f"model has no link {tip_link!r}")
    parent_joint = {j.find("child").get("link"): j for j in root.findall("joint")}
    links, joints = {tip_link}, set()
    link = tip_link
    while link in parent_joint:
        joint = parent_joint[link]
        joints.add(joint.get("name"))
        link = joint.find("parent").get("link")
        links.add(link)
    for el in list(root):
        if (el.tag == "link" and el.get("name") not in links) or (el.tag == "joint" and el.get("name") not in joints):
            root.remove(el)
    return root


def composed_urdf(comp: Composition) -> Path:
    """Write (once) and return the path of the composed URDF."""
    return _cached_file(_urdf_text(comp, None))


def chain_urdf(comp: Composition, tip_link: str) -> Path:
    """Write (once) and return the path of the composed model cut down to its chain to `tip_link`."""
    return _cached_file(_urdf_text(comp, tip_link))


@functools.cache
def _urdf_text(comp: Composition, tip_link: str | None) -> str:
    # memoised: composing parses every part's XML, and agents are loaded once per rollout
    root = compose(comp)
    return ET.tostring(root if tip_link is None else kinematic_chain(root, tip_link), encoding="unicode")


def _cached_file(text: str) -> Path:
    digest = hashlib.sha256(text.encode()).hexdigest()[:16]
    path = cache_dir() / f"{digest}.urdf"
    if not path.exists():
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(text)
        os.replace(tmp, path)  # atomic: concurrent workers may race here harmlessly
    return path


def joint_limits(comp: Composition, names) -> tuple[list[float], list[float]]:
    """(lower, upper) position limits of the named joints, read from the composed model."""
    joints = {j.get("name"): j for j in compose(comp).findall("joint")}
    lower, upper = [], []
    for n in names:
        lim = joints[n].find("limit") if n in joints else None
        if lim is None:
            raise ConfigError(f"joint {n!r} has no <limit> in the model")
        lower.append(float(lim.get("lower", "-3.14159265")))
        upper.append(float(lim.get("upper", "3.14159265")))
    return lower, upper
