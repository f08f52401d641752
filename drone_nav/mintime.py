"""Minimum-time reference: the fastest a point mass can cross a cylinder world (direct transcription).

:func:`accel_time_bound` (also ``drone_nav.analysis.accel_time_bound``) is a lower bound that ignores turns:
it flies the shortest path's *length* in a straight line. Around posts a real flight must also turn, and
turning at speed needs lateral acceleration from the same tilt budget. :func:`min_time_trajectory` finds the
flight time of a point mass in the horizontal plane with

* acceleration ``|a| <= a_max`` (the norm, i.e. the tilt budget shared by braking and turning),
* speed ``|v| <= v_max``,
* optionally ``|da/dt| <= j_max``: a drone changes its acceleration by tilting, so its tilt rate bounds
  this (:func:`airframe_jerk`); ``drone_nav.eval --min-time`` uses it,
* start at rest at the world's start, end anywhere within ``goal_radius`` of the goal (any velocity),
* the disc of radius ``footprint`` clear of every cylinder and wall,

by direct transcription: ``n`` intervals of equal length ``T / n`` with piecewise-constant acceleration
(positions and velocities are exact integrals of it), minimise ``T`` with SLSQP (scipy). Obstacle and
wall constraints hold at every node and interval midpoint, each against the sample's nearest cylinders
and every cylinder within ``reach`` of it; the result is then checked on a dense resampling of the same
polynomial flight (and solved again, with the cylinders chosen on it added, when it fails). SLSQP sees
the accelerations in units of ``a_max``, the time in units of its first guess and every constraint
divided by its typical size: unscaled, its line search failed on long detours. The solver starts from
the shortest collision-free path (:func:`drone_nav.world.solvable.smoothed_shortest_path`), flown at
half the limits with its corners rounded, so it finds the best flight of that path's homotopy class
(which side of each post it passes): a *local* optimum, so an achievable time for the point mass, not a
proof that nothing faster exists. It is the yardstick for "flying at the
limit": no drone under the same acceleration and speed limits can do much better along that way,
because the real one must also rotate to tilt (the point mass changes its acceleration instantly).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drone_nav.world.layout import World
from drone_nav.world.solvable import polyline_length, smoothed_shortest_path


@dataclass(frozen=True)
class MinTimeResult:
    """A point-mass minimum-time flight (see the module docstring)."""

    time_s: float
    """Flight time T to the goal disc, s."""
    pos: np.ndarray
    """(n + 1, 2) m, positions at the nodes t_k = k T / n."""
    vel: np.ndarray
    """(n + 1, 2) m/s, velocities at the nodes."""
    acc: np.ndarray
    """(n, 2) m/s^2, the (constant) acceleration over each interval."""
    min_clearance_m: float
    """Least footprint-to-obstacle (or wall) clearance over a dense resampling, m (>= -tol when solved)."""
    converged: bool
    """The solver met its tolerance and the dense check found no constraint violated beyond ``tol``."""
    message: str
    """The solver's message."""

    @property
    def path_length_m(self) -> float:
        """Length of the flight's horizontal path from the start to the goal disc's edge, m (the exact
        piecewise-quadratic flight, sampled 50 times per interval)."""
        return polyline_length(_dense_points(self.pos, self.vel, self.acc, self.time_s / len(self.acc), 50))

    def sample(self, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Positions (K, 2) m, velocities (K, 2) m/s and accelerations (K, 2) m/s^2 of the flight every ``dt`` s
        from 0 to ``time_s`` (the last sample at ``time_s`` itself): the exact piecewise-quadratic flight, not an
        interpolation of the nodes (a sample on a node takes the acceleration of the interval it starts)."""
        if not dt > 0:
            raise ValueError(f"MinTimeResult.sample: dt must be > 0 s, got {dt}")
        n = len(self.acc)
        h = self.time_s / n
        t = np.append(np.arange(0.0, self.time_s, dt), self.time_s)
        k = np.minimum(np.floor(t / h + 1e-9).astype(np.int64), n - 1)  # a node's sample starts its interval
        s = (t - k * h)[:, None]
        return (self.pos[k] + self.vel[k] * s + 0.5 * self.acc[k] * s * s, self.vel[k] + self.acc[k] * s,
                self.acc[k])


def accel_time_bound(length: float, v_max: float, a_max: float) -> float:
    """Least time (s) to cover ``length`` m from rest, with speed at most ``v_max`` m/s and acceleration at
    most ``a_max`` m/s^2 (no need to stop at the end, turns free): accelerate at ``a_max`` until ``v_max``,
    then cruise. A lower bound on any flight of that path length that starts hovering, when ``a_max``
    bounds the horizontal acceleration (the velocity loop clips its setpoint at ``max_acc_xy``).
    """
    if not (length >= 0.0 and v_max > 0.0 and a_max > 0.0):
        raise ValueError(f"accel_time_bound: need length >= 0, v_max > 0, a_max > 0; got {length}, {v_max}, "
                         f"{a_max}")
    ramp = v_max * v_max / (2.0 * a_max)  # distance to reach v_max, m
    if length <= ramp:
        return float(np.sqrt(2.0 * length / a_max))
    return float(v_max / a_max + (length - ramp) / v_max)


def _integrators(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Matrices M with v = dt M_v a, p_node = p0 + dt^2 M_p a, p_mid = p0 + dt^2 M_m a (one axis).

    Rows: nodes 0..n (velocity and position), midpoints of intervals 0..n-1.
    """
    k = np.arange(n + 1)[:, None]
    i = np.arange(n)[None, :]
    before = i < k
    m_v = before.astype(np.float64)
    m_p = np.where(before, k - i - 0.5, 0.0)
    km = np.arange(n)[:, None]
    m_m = np.where(i < km, km - i, 0.0) + np.where(i == km, 0.125, 0.0)
    return m_v, m_p, m_m


def _dense_points(pos: np.ndarray, vel: np.ndarray, acc: np.ndarray, dt: float, per: int) -> np.ndarray:
    """(n * per + 1, 2) positions of the piecewise-quadratic flight sampled ``per`` times per interval."""
    s = (np.arange(per) / per * dt)[None, :, None]  # (1, per, 1)
    pts = pos[:-1, None, :] + vel[:-1, None, :] * s + 0.5 * acc[:, None, :] * s * s
    return np.concatenate([pts.reshape(-1, 2), pos[-1:]], axis=0)


class _Transcription:
    """The NLP of :func:`min_time_trajectory`: variables z = (a_x (n), a_y (n), T); inequality constraints >= 0."""

    def __init__(self, world: World, a_max: float, v_max: float, footprint: float, j_max: float | None,
                 n: int) -> None:
        self.n, self.a_max, self.v_max, self.footprint, self.j_max = n, a_max, v_max, footprint, j_max
        self.p0 = np.asarray(world.start[:2], dtype=np.float64)
        self.goal = np.asarray(world.goal[:2], dtype=np.float64)
        self.goal_radius = float(world.goal_radius)
        self.cyl = np.asarray(world.cylinders[:, :3], dtype=np.float64)
        self.bounds = np.asarray(world.bounds, dtype=np.float64)
        self.m_v, self.m_p, m_m = _integrators(n)
        self.m_q = np.concatenate([self.m_p[1:], m_m])  # sample points: nodes 1..n, then midpoints 0..n-1
        self.rows = np.zeros(0, dtype=np.int64)  # obstacle constraints: sample row, cylinder
        self.cols = np.zeros(0, dtype=np.int64)

    def states(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]:
        """Accelerations (n, 2), node velocities and positions (n + 1, 2), sample points (2n, 2), dt."""
        n = self.n
        a = np.stack([z[:n], z[n:2 * n]], axis=1)
        dt = float(z[-1]) / n
        vel = dt * (self.m_v @ a)
        pos = self.p0 + dt * dt * (self.m_p @ a)
        q = self.p0 + dt * dt * (self.m_q @ a)
        return a, vel, pos, q, dt

    def choose_obstacles(self, z: np.ndarray, neighbours: int, reach: float) -> None:
        """Constrain each sample point of the flight ``z`` against its ``neighbours`` nearest cylinders and every
        cylinder less than ``reach`` m from its footprint, on top of those constrained before (a round's solve
        can move the flight a metre or more from the flight the cylinders were chosen on)."""
        if not len(self.cyl):
            return
        q = self.states(z)[3]
        dist = np.linalg.norm(q[:, None, :] - self.cyl[None, :, :2], axis=-1) - self.cyl[None, :, 2]
        k = min(neighbours, len(self.cyl))
        near = dist < self.footprint + reach
        near[np.arange(len(q))[:, None], np.argsort(dist, axis=1)[:, :k]] = True
        near[self.rows, self.cols] = True
        self.rows, self.cols = np.nonzero(near)

    def row_scale(self, tt: float) -> np.ndarray:
        """Each constraint's typical size, for the flight time ``tt`` s: the solver sees every constraint divided by
        it, so that all are O(1) (SLSQP is not scale-invariant; unscaled, its line search fails on long detours)."""
        n = self.n
        out = [np.full(n, self.a_max ** 2), np.full(n, self.v_max ** 2), [self.goal_radius ** 2], np.ones(8 * n)]
        if len(self.rows):
            out.append((self.cyl[self.cols, 2] + self.footprint) ** 2)
        if self.j_max is not None:
            out.append(np.full(n, (self.j_max * tt / n) ** 2))
        return np.concatenate(out)

    def _rows_jac(self, w: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """d(w . q_row)/da for sample rows ``rows`` with per-axis weights ``w`` (R, 2) -> (R, 2n)."""
        return np.concatenate([w[:, :1] * self.m_q[rows], w[:, 1:] * self.m_q[rows]], axis=1)

    def cons(self, z: np.ndarray) -> np.ndarray:
        a, vel, pos, q, dt = self.states(z)
        b, fp = self.bounds, self.footprint
        out = [self.a_max ** 2 - np.einsum("ij,ij->i", a, a),
               self.v_max ** 2 - np.einsum("ij,ij->i", vel[1:], vel[1:]),
               [self.goal_radius ** 2 - float(np.sum((pos[-1] - self.goal) ** 2))],
               q[:, 0] - b[0] - fp, b[2] - fp - q[:, 0], q[:, 1] - b[1] - fp, b[3] - fp - q[:, 1]]
        if len(self.rows):
            d = q[self.rows] - self.cyl[self.cols, :2]
            out.append(np.einsum("ij,ij->i", d, d) - (self.cyl[self.cols, 2] + fp) ** 2)
        if self.j_max is not None:
            da = np.diff(a, axis=0, prepend=np.zeros((1, 2)))  # from hover: the acceleration before is 0
            out.append((self.j_max * dt) ** 2 - np.einsum("ij,ij->i", da, da))
        return np.concatenate(out)

    def jac(self, z: np.ndarray) -> np.ndarray:
        n = self.n
        a, vel, pos, q, dt = self.states(z)
        tt = float(z[-1])
        dq_dt = 2.0 * (q - self.p0) / tt  # positions relative to the start scale with dt^2
        r = np.arange(n)
        ja = np.zeros((n, 2 * n + 1))
        ja[r, r], ja[r, n + r] = -2 * a[:, 0], -2 * a[:, 1]
        v1 = vel[1:]
        jv = np.concatenate([-2 * v1[:, :1] * dt * self.m_v[1:], -2 * v1[:, 1:] * dt * self.m_v[1:],
                             (-2 * np.einsum("ij,ij->i", v1, v1) / tt)[:, None]], axis=1)
        e = pos[-1] - self.goal
        jg = np.concatenate([-2 * e[0] * dt * dt * self.m_p[-1], -2 * e[1] * dt * dt * self.m_p[-1],
                             [-2 * float(e @ (2.0 * (pos[-1] - self.p0) / tt))]])[None, :]
        blocks = [ja, jv, jg]
        every = np.arange(len(q))
        for axis, sign in ((0, 1.0), (0, -1.0), (1, 1.0), (1, -1.0)):
            w = np.zeros((len(q), 2))
            w[:, axis] = sign * dt * dt
            blocks.append(np.concatenate([self._rows_jac(w, every), (sign * dq_dt[:, axis])[:, None]], axis=1))
        if len(self.rows):
            d = q[self.rows] - self.cyl[self.cols, :2]
            blocks.append(np.concatenate([self._rows_jac(2 * d * dt * dt, self.rows),
                                          np.einsum("ij,ij->i", 2 * d, dq_dt[self.rows])[:, None]], axis=1))
        if self.j_max is not None:
            da = np.diff(a, axis=0, prepend=np.zeros((1, 2)))
            jj = np.zeros((n, 2 * n + 1))
            for axis in (0, 1):
                jj[r, axis * n + r] = -2 * da[:, axis]
                jj[r[1:], axis * n + r[1:] - 1] = 2 * da[1:, axis]
            jj[:, -1] = 2 * self.j_max ** 2 * tt / (n * n)
            blocks.append(jj)
        return np.concatenate(blocks, axis=0)

    def initial_guess(self, path: np.ndarray, rounded: bool = False) -> np.ndarray:
        """z for ``path`` (P, 2) flown at half the limits: half ``a_max`` up to half ``v_max``, then cruise
        (least-squares accelerations through the timed points, lightly regularised). ``rounded``: regularised
        towards small steps of the acceleration too (from hover), so that the polyline's corners are rounded and the
        guess starts near the jerk limit rather than several times over it, but cuts further into the posts."""
        n = self.n
        arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
        cruise, acc = 0.5 * self.v_max, 0.5 * self.a_max
        ramp = cruise * cruise / (2 * acc)
        length = max(arc[-1] - 0.5 * self.goal_radius, 1e-3)
        t0 = np.sqrt(2 * length / acc) if length <= ramp else cruise / acc + (length - ramp) / cruise
        t = np.linspace(0.0, t0, n + 1)
        s = np.minimum(np.where(t <= cruise / acc, 0.5 * acc * t * t, ramp + cruise * (t - cruise / acc)), length)
        target = np.stack([np.interp(s, arc, path[:, 0]), np.interp(s, arc, path[:, 1])], axis=1)
        dt = t0 / n
        steps = np.eye(n) - np.eye(n, k=-1)  # a_k - a_(k-1), a_(-1) = 0
        lhs = np.concatenate([self.m_p[1:] * dt * dt, (0.3 if rounded else 0.0) * steps, 1e-2 * np.eye(n)])
        a = [np.linalg.lstsq(lhs, np.concatenate([target[1:, j] - self.p0[j], np.zeros(2 * n)]), rcond=None)[0]
             for j in range(2)]
        return np.concatenate([a[0], a[1], [t0]])


def min_time_trajectory(world: World, a_max: float, v_max: float, footprint: float, j_max: float | None = None,
                        n: int = 80, neighbours: int = 4, reach: float = 2.0, tol: float = 0.01,
                        max_rounds: int = 4, max_iter: int = 300) -> MinTimeResult | None:
    """The fastest point-mass flight from the world's start (at rest) to its goal disc; see the module.

    Args:
        world: a static cylinder world (meshes and movers are refused: the reference is for cylinders).
        a_max: horizontal acceleration limit, m/s^2 (the controller's ``max_acc_xy``).
        v_max: speed limit, m/s (the task's Max_speed, ``speed_limit``).
        footprint: drone disc radius kept clear of cylinders and walls, m.
        j_max: limit on the rate of change of the acceleration vector, m/s^3 (None: none, the plain point
            mass). A drone changes its horizontal acceleration by tilting, so its tilt rate bounds this
            (:func:`airframe_jerk`); the flight starts hovering, with zero acceleration.
        n: number of intervals of the transcription.
        neighbours: obstacle constraints per sample point: at least the nearest this many cylinders, chosen
            each round from the previous round's flight (and kept for the rounds after).
        reach: ... and every cylinder whose surface is within this many metres of the sample's footprint
            (a solve moves the flight far from its start: constraining only the nearest let it through posts).
        tol: clearance (m) and relative limit tolerance the dense check allows.
        max_rounds: solves with re-chosen neighbours before giving up on a clean dense check.
        max_iter: SLSQP iterations per solve.

    Returns:
        The flight (``converged`` False if no round passed the dense check), or None when no
        collision-free path exists from start to goal.
    """
    if len(world.meshes) or len(world.movers):
        raise ValueError(f"min_time_trajectory: world {world.name!r} has mesh obstacles or moving cylinders; "
                         "the minimum-time reference handles static cylinders only")
    if not (a_max > 0 and v_max > 0 and footprint >= 0 and n >= 4 and neighbours >= 1 and reach >= 0
            and max_rounds >= 1 and (j_max is None or j_max > 0)):
        raise ValueError(f"min_time_trajectory: need a_max > 0, v_max > 0, footprint >= 0, j_max None or > 0, "
                         f"n >= 4, neighbours >= 1, reach >= 0, max_rounds >= 1; got {a_max}, {v_max}, {footprint}, "
                         f"{j_max}, {n}, {neighbours}, {reach}, {max_rounds}")
    found = smoothed_shortest_path(world, footprint)
    if found is None:
        return None
    # No flight reaches the goal disc sooner than straight at the limits: a round that ends sooner has diverged.
    straight = float(np.linalg.norm(world.goal[:2] - world.start[:2])) - float(world.goal_radius)
    floor = accel_time_bound(max(straight, 0.0), v_max, a_max)
    result = None
    # SLSQP from a local start is not sure to converge: from the plain guess first, else from the rounded one (each
    # converges on maps where the other diverges: measured on the hand-made suite's tight rows and gate field).
    for rounded in (False, True):
        nlp = _Transcription(world, a_max, v_max, footprint, j_max, n)  # its cylinders chosen afresh
        result = _solve(world, nlp, nlp.initial_guess(found[0], rounded), neighbours, reach, tol, max_rounds, max_iter,
                        floor)
        if result.converged:
            break
    return result


def _solve(world: World, nlp: _Transcription, z: np.ndarray, neighbours: int, reach: float, tol: float,
           max_rounds: int, max_iter: int, floor: float) -> MinTimeResult:
    """Up to ``max_rounds`` SLSQP solves of ``nlp`` from the guess ``z``, each from the last with the cylinders
    re-chosen on it: the first flight that passes the dense check, else the last (given up early, as diverged, when
    a flight is sooner than ``floor`` s)."""
    from scipy.optimize import minimize

    # The solver works on scaled variables x = z / zs (accelerations in units of a_max, the time in units of the
    # guess's) and scaled constraints (each divided by its typical size, _Transcription.row_scale).
    n = nlp.n
    zs = np.concatenate([np.full(2 * n, nlp.a_max), [z[-1]]])
    grad = np.zeros(2 * n + 1)
    grad[-1] = zs[-1]
    bounds = [(None, None)] * (2 * n) + [(1e-2 / zs[-1], None)]
    for _ in range(max_rounds):
        nlp.choose_obstacles(z, neighbours, reach)
        rs = nlp.row_scale(float(z[-1]))
        res = minimize(lambda x: x[-1] * zs[-1], z / zs, jac=lambda x: grad, method="SLSQP", bounds=bounds,
                       constraints=[{"type": "ineq", "fun": lambda x, rs=rs: nlp.cons(x * zs) / rs,
                                     "jac": lambda x, rs=rs: nlp.jac(x * zs) * zs[None, :] / rs[:, None]}],
                       options={"maxiter": max_iter, "ftol": 1e-6})
        z = res.x * zs
        result = _checked(world, nlp, z, tol, str(res.message), bool(res.success))
        if result.converged or result.time_s < 0.99 * floor:
            break
    return result


def _checked(world: World, nlp: _Transcription, z: np.ndarray, tol: float, message: str, success: bool
             ) -> MinTimeResult:
    """The flight ``z`` of ``nlp`` as a result, ``converged`` where the solver succeeded and a dense resampling meets
    every limit and clearance to ``tol``."""
    a, vel, pos, _, dt = nlp.states(z)
    clear = float(world.clearance(_dense_points(pos, vel, a, dt, 16), walls=True).min()) - nlp.footprint
    jerk = float(np.linalg.norm(np.diff(a, axis=0, prepend=np.zeros((1, 2))), axis=1).max()) / dt
    ok = (success and clear >= -tol
          and float(np.linalg.norm(a, axis=1).max()) <= nlp.a_max * (1 + tol)
          and (nlp.j_max is None or jerk <= nlp.j_max * (1 + tol))
          and float(np.linalg.norm(vel, axis=1).max()) <= nlp.v_max * (1 + tol)
          and float(np.linalg.norm(pos[-1] - nlp.goal)) <= nlp.goal_radius * (1 + tol))
    return MinTimeResult(time_s=float(z[-1]), pos=pos, vel=vel, acc=a, min_clearance_m=clear, converged=ok,
                         message=message)


def airframe_jerk(a_max: float, max_tilt_rate: float, g: float = 9.81) -> float:
    """The fastest a drone's horizontal acceleration can change, m/s^3, when it tilts at most ``max_tilt_rate``
    rad/s (the controller's ``max_rate_rp``) and accelerates at most ``a_max`` m/s^2 at constant altitude.

    Horizontal acceleration at tilt theta is g tan(theta), so |da/dt| <= g sec^2(theta) |d theta/dt|, largest at
    the tilt of ``a_max``: g (1 + (a_max / g)^2) max_tilt_rate. Using the largest keeps the jerk-limited
    reference a bound no such drone can beat (a tilting drone near level changes its acceleration slower).
    """
    if not (a_max > 0 and max_tilt_rate > 0 and g > 0):
        raise ValueError(f"airframe_jerk: need a_max, max_tilt_rate, g > 0; got {a_max}, {max_tilt_rate}, {g}")
    return float(g * (1.0 + (a_max / g) ** 2) * max_tilt_rate)
