"""Offscreen rendering: videos of recorded flights (EGL/OSMesa) and the paper-style plots.

Set ``MUJOCO_GL=egl`` (or ``osmesa``) before importing mujoco for headless machines; the CLIs do.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from drone_nav import gl, names
from drone_nav.config import DroneConfig
from drone_nav.flights import Flights
from drone_nav.world.build import build_model

VIEWS: dict[str, tuple[str, ...]] = {"both": (names.CHASE_CAMERA, names.TOP_CAMERA), "chase": (names.CHASE_CAMERA,),
                                     "top": (names.TOP_CAMERA,)}
"""Video views (``eval --video-view``) -> the cameras drawn side by side, left to right."""
TRAIL_RGBA = (1.0, 0.4, 0.0, 1.0)
"""Colour of the trail flown so far in the top view (orange)."""
TRAIL_RADIUS = 0.08
"""Radius of the trail's capsules, m (about 3 px wide at 240 px over a 14 m arena)."""
TRAIL_SEGMENTS = 200
"""Most capsules a trail is drawn with (longer episodes are subsampled; the newest point is always kept)."""


def trail_points(pos: np.ndarray, t: int, max_segments: int = TRAIL_SEGMENTS) -> np.ndarray:
    """Points (K, 3) m of the path flown up to control step ``t`` of ``pos`` (T, 3): every step, or every
    k-th so that at most ``max_segments`` segments join them; always starts at step 0 and ends at step t."""
    stride = max(1, -(-t // max_segments))
    idx = np.unique(np.append(np.arange(0, t + 1, stride), t))
    return pos[idx]


def add_trail(scene: mujoco.MjvScene, points: np.ndarray, rgba: Sequence[float] = TRAIL_RGBA,
              radius: float = TRAIL_RADIUS) -> int:
    """Append capsules joining consecutive ``points`` (K, 3) m to ``scene`` (after ``update_scene``), as far as
    the scene's geom buffer allows; returns how many were added."""
    added = 0
    colour = np.asarray(rgba, dtype=np.float32)
    for a, b in itertools.pairwise(points):
        if scene.ngeom >= scene.maxgeom:
            break
        if np.linalg.norm(b - a) < 1e-6:  # hovering: nothing to draw
            continue
        g = scene.geoms[scene.ngeom]
        mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_CAPSULE, np.zeros(3), np.zeros(3), np.eye(3).ravel(), colour)
        mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_CAPSULE, radius, a.astype(np.float64), b.astype(np.float64))
        g.category = mujoco.mjtCatBit.mjCAT_DECOR
        scene.ngeom += 1
        added += 1
    return added


def render_frames(flights: Flights, episode: int = 0, width: int = 640, height: int = 480, view: str = "both",
                  drone_cfg: DroneConfig | None = None, progress: bool = True, max_frames: int | None = None,
                  trail: bool = True) -> list[np.ndarray]:
    """Frames (H, V * W, 3) uint8 of one recorded episode, one per control step (50 fps).

    ``view`` (:data:`VIEWS`): 'both' = the chase camera and the orthographic top view side by side (V = 2),
    'chase' or 'top' alone (V = 1). With ``trail`` the top view draws the path flown so far (:func:`add_trail`).
    Shadows are off. Raises ValueError for an unknown view or a size outside the offscreen buffer
    (:func:`drone_nav.gl.check_size`) and :class:`drone_nav.gl.RenderError` when no OpenGL backend works.
    """
    if view not in VIEWS:
        raise ValueError(f"view must be one of {', '.join(VIEWS)}, got {view!r}")
    world = flights.worlds[episode]
    model = build_model(world, drone_cfg, n_mover_slots=flights.mocap.shape[2]).model
    renderer = gl.make_renderer(model, width, height)
    data = mujoco.MjData(model)
    n = int(flights.steps[episode]) + 1
    if max_frames is not None:
        n = min(n, max_frames)
    frames = []
    steps = range(n)
    if progress:
        from tqdm import tqdm

        steps = tqdm(steps, desc="rendering", unit="frame")
    try:
        for t in steps:
            data.qpos[:] = flights.qpos[episode, t]
            data.mocap_pos[:] = flights.mocap[episode, t]
            mujoco.mj_kinematics(model, data)
            mujoco.mj_comPos(model, data)  # subtree centres of mass: the tracking camera follows them
            mujoco.mj_camlight(model, data)
            views = []
            for cam in VIEWS[view]:
                renderer.update_scene(data, camera=cam)
                renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
                if trail and cam == names.TOP_CAMERA:
                    add_trail(renderer.scene, trail_points(flights.pos[episode], t))
                views.append(renderer.render())
            frames.append(np.concatenate(views, axis=1))
    finally:
        renderer.close()
    return frames


def write_video(frames: Sequence[np.ndarray], path: str | Path, fps: int = 50) -> Path:
    """Encode frames to ``path`` (mp4 via imageio-ffmpeg), written to a temp file then moved into place."""
    import imageio.v2 as imageio

    path = Path(path)
    tmp = path.with_name(f".{path.stem}.tmp{path.suffix}")
    with imageio.get_writer(tmp, fps=fps, codec="libx264", quality=7, macro_block_size=16) as w:
        for f in frames:
            w.append_data(f)
    tmp.replace(path)
    return path


def plot_flights(groups: dict[str, Flights], path: str | Path, episode_limit: int = 20) -> Path:
    """Figure 12/13b style (:func:`flights_figure`), saved as a PNG to ``path``."""
    import matplotlib.pyplot as plt

    fig = flights_figure(groups, episode_limit)
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def flights_figure(groups: dict[str, Flights], episode_limit: int = 20) -> Any:
    """Figure 12/13b style: X-Y trajectories over the obstacle map, and speed / commanded speed vs time.

    ``groups`` maps what each pilot is (the legend label, e.g. 'PPO policy', 'PID baseline 3 m/s';
    :func:`drone_nav.eval.pilot_title`) to its flights (same world expected). Returns the matplotlib Figure.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, axv) = plt.subplots(1, 2, figsize=(13, 5.5), gridspec_kw={"width_ratios": [1, 1.3]})
    first = next(iter(groups.values()))
    w = first.worlds[0]
    for x, y, r, _ in w.cylinders:
        ax.add_patch(plt.Circle((x, y), r, color="0.35"))
    for m in w.meshes:
        fp = m.footprint_xy
        ax.fill(fp[:, 0], fp[:, 1], color="0.55")
    for j, (x, y, r, _, _, _) in enumerate(w.movers):
        ax.add_patch(plt.Circle((x, y), r, fill=False, color="firebrick", label="moving (t=0)" if j == 0 else None))
        k = int(first.steps[0]) + 1
        ax.plot(first.mocap[0, :k, j, 0], first.mocap[0, :k, j, 1], ":", color="firebrick", lw=1)
    ax.plot(*w.start[:2], "o", color="tab:blue", ms=10, label="start")
    ax.add_patch(plt.Rectangle(w.goal[:2] - 0.3, 0.6, 0.6, color="gold", label="goal"))
    ax.add_patch(plt.Circle(w.goal[:2], w.goal_radius, fill=False, ls="--", color="goldenrod"))
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for c, (label, f) in zip(colors[1:], groups.items(), strict=False):
        for i in range(min(len(f.steps), episode_limit)):
            k = int(f.steps[i]) + 1
            ax.plot(f.pos[i, :k, 0], f.pos[i, :k, 1], color=c, lw=1.2, alpha=0.8, label=label if i == 0 else None)
        t = np.arange(int(f.steps[0]) + 1) * f.dt
        k = int(f.steps[0]) + 1
        axv.plot(t, np.linalg.norm(f.vel[0, :k, :2], axis=1), color=c, label=f"{label} speed")
        axv.plot(t[:-1], np.linalg.norm(f.cmd[0, :k - 1], axis=1), color=c, ls="--", label=f"{label} command")
    b = w.bounds
    ax.set(xlim=(b[0], b[2]), ylim=(b[1], b[3]), aspect="equal", xlabel="x (m)", ylabel="y (m)",
           title=f"trajectories: {w.name}")
    ax.legend(loc="upper left", fontsize=8)
    axv.set(xlabel="time (s)", ylabel="horizontal speed (m/s)", title="speed and commanded speed (episode 0)")
    axv.grid(alpha=0.3)
    axv.legend(fontsize=8)
    fig.tight_layout()
    return fig
