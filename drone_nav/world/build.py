"""World -> MuJoCo model: the airframe spec plus the arena's geoms, compiled with parameters written.

Cylinders go into a fixed number of *slots* (geoms ``obstacle_0 ... obstacle_{n-1}``). A slot that
the world does not use is parked out of reach below the floor. Because the model's structure then
depends only on the slot count, one compiled model serves every world with at most that many
cylinders: :func:`cylinder_geometry` gives the slot poses and sizes for a world, which a single
simulation writes into ``model.geom_pos/geom_size`` and a batch into per-simulation fields
(``Batch.expand``). After moving static geoms MuJoCo must re-run ``mj_setConst`` (bounding volumes),
or collisions with the moved geoms go undetected.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import mujoco
import numpy as np

from drone_nav import names
from drone_nav.airframe import airframe_spec, write_params
from drone_nav.config import DroneConfig
from drone_nav.world.layout import World

PARK_DEPTH = 100.0
"""Unused cylinder slots sit this far below the floor, m."""
GOAL_BOX = 0.3
"""Half size of the yellow goal box (visual only), m."""
MESH_RGBA = (0.55, 0.5, 0.45, 1.0)
CYLINDER_RGBA = (0.35, 0.55, 0.35, 1.0)
MOVER_RGBA = (0.75, 0.3, 0.25, 1.0)
TOP_HEIGHT = 20.0
"""Height of the orthographic top camera, m."""
MAX_ORTHO_VIEW = 170.0
"""Largest view height (m) of the orthographic top camera (MuJoCo requires fovy < 180)."""
PERSPECTIVE_FOVY = 45.0
"""Vertical field of view of the top camera over arenas too large for the orthographic one, degrees."""


@dataclass(frozen=True)
class WorldModel:
    """A compiled model with the ids needed to re-target it at another world."""

    model: mujoco.MjModel
    """The compiled model (drone + arena), parameters written."""
    cylinder_geoms: np.ndarray
    """Geom ids of the cylinder slots, (n_slots,) int."""
    goal_site: int
    """Site id of the goal box."""
    start_site: int
    """Site id of the start marker."""
    mover_mocap: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    """Mocap ids of the moving-cylinder slots, (n_mover_slots,) int."""

    @property
    def n_slots(self) -> int:
        """Number of cylinder slots."""
        return int(self.cylinder_geoms.size)


def cylinder_geometry(world: World, n_slots: int) -> tuple[np.ndarray, np.ndarray]:
    """Slot poses and sizes for ``world``: ``pos`` (n_slots, 3) m and ``size`` (n_slots, 3) m (MuJoCo
    cylinder size = radius, half height). Raises ValueError if the world has more cylinders."""
    k = world.n_cylinders
    if k > n_slots:
        raise ValueError(f"world {world.name!r} has {k} cylinders but the model has only {n_slots} slots")
    pos = np.zeros((n_slots, 3))
    size = np.zeros((n_slots, 3))
    c = world.cylinders
    pos[:k, 0], pos[:k, 1], pos[:k, 2] = c[:, 0], c[:, 1], 0.5 * c[:, 3]
    size[:k, 0], size[:k, 1] = c[:, 2], 0.5 * c[:, 3]
    # Parked slots: a small cylinder far below the floor (never touched, never seen by a ray).
    pos[k:] = [0.0, 0.0, -PARK_DEPTH]
    size[k:] = [0.05, 0.05, 0.0]
    return pos, size


def mover_positions(movers: np.ndarray, n_slots: int) -> np.ndarray:
    """Mocap positions (n_slots, 3) m of moving cylinders (M, 6) at their current x, y; unused slots parked."""
    if len(movers) > n_slots:
        raise ValueError(f"{len(movers)} moving cylinders but the model has only {n_slots} mover slots")
    pos = np.tile([0.0, 0.0, -PARK_DEPTH], (n_slots, 1))
    k = len(movers)
    pos[:k, 0], pos[:k, 1], pos[:k, 2] = movers[:, 0], movers[:, 1], 0.5 * movers[:, 3]
    return pos


def top_camera(world: World) -> tuple[list[float], float, int]:
    """The top-down camera over the whole arena: ``(pos (3,) m, fovy, projection)``.

    Orthographic (``fovy`` = the view height, m) while the arena fits MuJoCo's fovy limit (< 180); larger
    arenas get a perspective camera (``fovy`` = PERSPECTIVE_FOVY degrees) high enough to see all of it, so any
    arena size builds. Either way the view spans ``1.05 x`` the arena's larger side.
    """
    b = world.bounds
    cx, cy = 0.5 * (b[0] + b[2]), 0.5 * (b[1] + b[3])
    view = 1.05 * max(b[2] - b[0], b[3] - b[1])
    if view < MAX_ORTHO_VIEW:
        return [cx, cy, TOP_HEIGHT], view, int(mujoco.mjtProjection.mjPROJ_ORTHOGRAPHIC)
    z = 0.5 * view / np.tan(np.radians(0.5 * PERSPECTIVE_FOVY))  # the floor's view spans `view` (> 200 m up)
    return [cx, cy, z], PERSPECTIVE_FOVY, int(mujoco.mjtProjection.mjPROJ_PERSPECTIVE)


def build_world_spec(world: World, cfg: DroneConfig | None = None, n_slots: int | None = None,
                     n_mover_slots: int | None = None) -> mujoco.MjSpec:
    """The airframe spec with the arena of ``world`` added (cylinder slots, mover slots, meshes, goal, cameras).

    Moving cylinders are mocap bodies ``mover_<i>`` (positions are state: ``mocap_pos``), all of one
    size (the first mover's radius and height, or the world's cylinder defaults).
    """
    cfg = DroneConfig() if cfg is None else cfg
    n = world.n_cylinders if n_slots is None else n_slots
    nm = len(world.movers) if n_mover_slots is None else n_mover_slots
    spec = airframe_spec(cfg)
    wb = spec.worldbody
    floor = spec.geom(names.FLOOR)
    b = world.bounds
    floor.size = [0.5 * (b[2] - b[0]) + 2.0, 0.5 * (b[3] - b[1]) + 2.0, 0.05]
    floor.pos = [0.5 * (b[0] + b[2]), 0.5 * (b[1] + b[3]), 0.0]
    pos, size = cylinder_geometry(world, n)
    for i in range(n):
        wb.add_geom(name=f"{names.OBSTACLE_PREFIX}{i}", type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                    pos=pos[i].tolist(), size=size[i].tolist(), rgba=list(CYLINDER_RGBA),
                    group=names.OBSTACLE_GROUP, contype=1, conaffinity=1)
    mpos = mover_positions(world.movers, nm)
    r, h = (world.movers[0, 2], world.movers[0, 3]) if len(world.movers) else (0.25, 3.0)
    for i in range(nm):
        body = wb.add_body(name=f"{names.MOVER_PREFIX}{i}", mocap=True, pos=mpos[i].tolist())
        body.add_geom(name=f"{names.MOVER_PREFIX}{i}_geom", type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                      size=[r, 0.5 * h, 0.0], rgba=list(MOVER_RGBA), group=names.OBSTACLE_GROUP,
                      contype=1, conaffinity=1)
    for j, mesh in enumerate(world.meshes):
        mname = f"{names.MESH_PREFIX}{j}"
        spec.add_mesh(name=mname, uservert=mesh.vertices.ravel().tolist(), userface=mesh.faces.ravel().tolist())
        wb.add_geom(name=mname, type=mujoco.mjtGeom.mjGEOM_MESH, meshname=mname, rgba=list(MESH_RGBA),
                    group=names.OBSTACLE_GROUP, contype=1, conaffinity=1)
    wb.add_site(name=names.GOAL_SITE, type=mujoco.mjtGeom.mjGEOM_BOX, pos=world.goal.tolist(),
                size=[GOAL_BOX] * 3, rgba=[1.0, 0.85, 0.0, 0.8])
    wb.add_site(name=names.START_SITE, type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                pos=[world.start[0], world.start[1], 0.005], size=[0.3, 0.005, 0.0], rgba=[0.2, 0.4, 1.0, 0.8])
    pos, fovy, proj = top_camera(world)
    wb.add_camera(name=names.TOP_CAMERA, pos=pos, fovy=fovy, proj=proj)
    spec.body(names.BODY).add_camera(name=names.CHASE_CAMERA, mode=mujoco.mjtCamLight.mjCAMLIGHT_TRACKCOM,
                                     pos=[-3.0, -3.0, 2.5], xyaxes=[0.7071, -0.7071, 0, 0.35, 0.35, 0.87])
    return spec


def build_model(world: World, cfg: DroneConfig | None = None, n_slots: int | None = None,
                n_mover_slots: int | None = None) -> WorldModel:
    """Compile ``world`` with the drone (``n_slots`` cylinder and ``n_mover_slots`` mover slots, default the
    world's counts)."""
    cfg = DroneConfig() if cfg is None else cfg
    spec = build_world_spec(world, cfg, n_slots, n_mover_slots)
    nm = len(world.movers) if n_mover_slots is None else n_mover_slots
    model = spec.compile()
    write_params(model, cfg)
    n = world.n_cylinders if n_slots is None else n_slots
    geoms = np.array([model.geom(f"{names.OBSTACLE_PREFIX}{i}").id for i in range(n)], dtype=np.int64)
    mocap = np.array([model.body_mocapid[model.body(f"{names.MOVER_PREFIX}{i}").id] for i in range(nm)],
                     dtype=np.int64)
    return WorldModel(model=model, cylinder_geoms=geoms, goal_site=model.site(names.GOAL_SITE).id,
                      start_site=model.site(names.START_SITE).id, mover_mocap=mocap)
