"""Finding a URDF by a short name and checking it can be loaded, before a cell exists.

PyBullet answers a broken URDF with a C-level message on stdout and a bare `pybullet.error`, and a missing
mesh with a warning and an invisible body; the checks here give the one line a user can act on instead.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import pybullet_data

MAX_URDF_BYTES = 16 * 1024 * 1024  # a URDF is XML text; meshes are separate files


def find_urdf(name: str) -> Path | None:
    """A URDF file by path, or by a short name in pybullet_data or here: `random_urdfs/602` and `soccerball`
    name `random_urdfs/602/602.urdf` and `soccerball.urdf`. None when nothing matches."""
    if not name.strip() or "\0" in name or len(name) > 1024 or name.endswith("/"):
        return None
    stem = Path(name)
    candidates = [stem] if name.endswith(".urdf") else [stem.with_name(stem.name + ".urdf"), stem / f"{stem.name}.urdf"]
    for root in (Path(), Path(pybullet_data.getDataPath())):
        for candidate in candidates:
            try:
                if (root / candidate).is_file():
                    return (root / candidate).resolve()
            except OSError:  # a name too long for the file system
                return None
    return None


def check_urdf(path: Path) -> None:
    """Raise ValueError with one line when `path` is not a URDF PyBullet can load with all of its meshes."""
    try:
        if path.stat().st_size > MAX_URDF_BYTES:
            raise ValueError(f"{path}: too large for a URDF ({path.stat().st_size // 2**20} MiB)")
        root = ET.parse(path).getroot()
    except OSError as err:
        raise ValueError(f"{path}: cannot read the URDF ({err.strerror})") from None
    except ET.ParseError as err:
        raise ValueError(f"{path}: not a valid URDF: broken XML ({err})") from None
    if root.tag != "robot":
        raise ValueError(f"{path}: not a valid URDF: the root element is <{root.tag}>, not <robot>")
    if root.find("link") is None:
        raise ValueError(f"{path}: not a valid URDF: it has no <link>")
    links = {link.get("name") for link in root.findall("link")}
    for joint in root.findall("joint"):
        for end in ("parent", "child"):
            node = joint.find(end)
            if node is None or node.get("link") not in links:
                raise ValueError(f"{path}: not a valid URDF: joint {joint.get('name')!r} has no {end} link among its links")
    for mesh in root.iter("mesh"):
        filename = mesh.get("filename", "")
        if not filename:
            raise ValueError(f"{path}: not a valid URDF: a <mesh> without a filename")
        local = filename.removeprefix("package://")
        if not (path.parent / local).is_file():
            raise ValueError(f"{path}: mesh file not found: {filename}")
