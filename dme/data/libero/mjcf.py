"""Load an MJCF model with MuJoCo, pose its joints, and take each visual geom as a triangle mesh in world pose.

The MJCF is patched before compiling, for geometry only: textures are dropped (some LIBERO files name one texture
twice, and none is needed to see shape) and the compiler gets a lower bound on mass and inertia (some
files compute inertia from a geom group that is empty, which MuJoCo refuses for moving bodies). Joint values
are set in ``qpos`` and ``mj_forward`` puts every body where the joints say.

    from dme.data.libero.mjcf import ArticulatedModel
    m = ArticulatedModel.load(xml_path)
    geoms = m.posed_geoms({"top_level": -0.08})
"""

from __future__ import annotations

import os
import tempfile
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
import open3d as o3d

VISUAL_GROUP = 1  # the LIBERO files put visual meshes in geom group 1 and collision shapes in group 0


@dataclass(frozen=True)
class JointInfo:
    name: str
    kind: str  # "slide" | "hinge"
    body: str
    lo: float
    hi: float


@dataclass
class PosedGeom:
    """One visual geom, triangulated, in the world frame of the MJCF."""

    body: str
    name: str
    mesh: str  # the mesh asset's name, "" for a primitive
    material: str
    alpha: float
    vertices: np.ndarray  # (V,3) float64
    triangles: np.ndarray  # (T,3) int32
    reflectance: float = 0.0  # the material's (MuJoCo's 0..1 mirror reflectance)


def _patched_xml(path: Path) -> str:
    tree = ET.parse(path)
    root = tree.getroot()
    for asset in root.iter("asset"):
        for child in list(asset):
            if child.tag in ("texture", "hfield"):
                asset.remove(child)
    for material in root.iter("material"):
        material.attrib.pop("texture", None)
    compiler = root.find("compiler")
    if compiler is None:
        compiler = ET.SubElement(root, "compiler")
        root.remove(compiler)
        root.insert(0, compiler)
    compiler.set("boundmass", "1e-4")
    compiler.set("boundinertia", "1e-8")
    return ET.tostring(root, encoding="unicode")


def _primitive(kind: int, size: np.ndarray) -> o3d.geometry.TriangleMesh | None:
    g = mujoco.mjtGeom
    if kind == g.mjGEOM_BOX:
        m = o3d.geometry.TriangleMesh.create_box(*(2 * size[:3]))
        return m.translate(-size[:3])
    if kind == g.mjGEOM_SPHERE:
        return o3d.geometry.TriangleMesh.create_sphere(size[0], resolution=12)
    if kind == g.mjGEOM_ELLIPSOID:
        m = o3d.geometry.TriangleMesh.create_sphere(1.0, resolution=12)
        m.vertices = o3d.utility.Vector3dVector(np.asarray(m.vertices) * size[:3])
        return m
    if kind == g.mjGEOM_CYLINDER:
        return o3d.geometry.TriangleMesh.create_cylinder(size[0], 2 * size[1], resolution=24)
    if kind == g.mjGEOM_CAPSULE:
        m = o3d.geometry.TriangleMesh.create_cylinder(size[0], 2 * size[1], resolution=24)
        for z in (-size[1], size[1]):
            m += o3d.geometry.TriangleMesh.create_sphere(size[0], resolution=12).translate((0, 0, z))
        return m
    return None  # planes, height fields: not part of these objects


class ArticulatedModel:
    """A compiled MJCF and its joints; :meth:`posed_geoms` gives the visual geometry at given joint values."""

    def __init__(self, model: mujoco.MjModel, source: Path) -> None:
        self.model = model
        self.data = mujoco.MjData(model)
        self.source = source
        m = model
        self.joints = {
            mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j): JointInfo(
                name=mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j),
                kind={mujoco.mjtJoint.mjJNT_SLIDE: "slide", mujoco.mjtJoint.mjJNT_HINGE: "hinge"}.get(
                    m.jnt_type[j], "free"
                ),
                body=mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, m.jnt_bodyid[j]) or "",
                lo=float(m.jnt_range[j][0]),
                hi=float(m.jnt_range[j][1]),
            )
            for j in range(m.njnt)
        }
        self._local: list[tuple[int, np.ndarray, np.ndarray]] = []  # geom id, local vertices, triangles
        for gi in range(m.ngeom):
            if m.geom_group[gi] != VISUAL_GROUP or m.geom_rgba[gi][3] == 0:
                continue
            if m.geom_type[gi] == mujoco.mjtGeom.mjGEOM_MESH:
                mid = m.geom_dataid[gi]
                va, vn = m.mesh_vertadr[mid], m.mesh_vertnum[mid]
                fa, fn = m.mesh_faceadr[mid], m.mesh_facenum[mid]
                verts = np.array(m.mesh_vert[va : va + vn], np.float64)
                tris = np.array(m.mesh_face[fa : fa + fn], np.int32)
            else:
                prim = _primitive(int(m.geom_type[gi]), np.asarray(m.geom_size[gi], np.float64))
                if prim is None:
                    continue
                verts = np.asarray(prim.vertices, np.float64)
                tris = np.asarray(prim.triangles, np.int32)
            self._local.append((gi, verts, tris))

    @classmethod
    def load(cls, path: str | Path) -> ArticulatedModel:
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"{path}: no such MJCF file")
        # compile from a patched copy beside the original, so relative mesh paths resolve as in the original
        fd, tmp = tempfile.mkstemp(suffix=".xml", prefix=f".{path.stem}-", dir=path.parent)
        try:
            with os.fdopen(fd, "w") as f:
                f.write(_patched_xml(path))
            model = mujoco.MjModel.from_xml_path(tmp)
        except ValueError as e:
            raise ValueError(f"{path}: MuJoCo could not compile it: {e}") from e
        finally:
            Path(tmp).unlink(missing_ok=True)
        return cls(model, path)

    def posed_geoms(self, joint_values: dict[str, float] | None = None) -> list[PosedGeom]:
        """Every visual geom at ``joint_values`` (others at 0), in world pose; a value outside its range is refused."""
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        for name, value in (joint_values or {}).items():
            if name not in self.joints:
                raise KeyError(f"{self.source.name}: no joint {name!r}; joints: {sorted(self.joints)}")
            j = self.joints[name]
            if not j.lo - 1e-9 <= value <= j.hi + 1e-9:
                raise ValueError(f"{self.source.name}: {name} = {value} outside its range [{j.lo}, {j.hi}]")
            d.qpos[m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)]] = value
        mujoco.mj_forward(m, d)
        out = []
        for gi, verts, tris in self._local:
            rot = d.geom_xmat[gi].reshape(3, 3)
            mat = int(m.geom_matid[gi])
            mesh_id = int(m.geom_dataid[gi]) if m.geom_type[gi] == mujoco.mjtGeom.mjGEOM_MESH else -1
            alpha = float(m.mat_rgba[mat][3]) if mat >= 0 else float(m.geom_rgba[gi][3])
            out.append(
                PosedGeom(
                    body=mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, m.geom_bodyid[gi]) or "",
                    name=mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, gi) or "",
                    mesh=(mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_MESH, mesh_id) or "") if mesh_id >= 0 else "",
                    material=(mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_MATERIAL, mat) or "") if mat >= 0 else "",
                    alpha=alpha,
                    vertices=verts @ rot.T + d.geom_xpos[gi],
                    triangles=tris,
                    reflectance=float(m.mat_reflectance[mat]) if mat >= 0 else 0.0,
                )
            )
        return out
