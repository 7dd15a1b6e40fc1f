"""ObstacleLine's obstacle draws, compiled: a task's obstacles and the witness that clears them, in one call.

:class:`bfr_gym.envs.obstacle_sampler.ObstacleSampler` says what is placed and why; this is its arithmetic. Every
test is MuJoCo's own, called from compiled code through ``ctypes`` (:func:`bfr_gym.envs.mujoco_calls.geometry_calls`)
on the sampler's probe ``MjData``: ``mj_kinematics`` for the arm's geoms at a configuration, ``mj_collision``
(counted by the contact sensor) for the witness's own contacts, and ``mj_geomDistance`` for every distance to a
candidate obstacle, with the arm geoms' poses of each configuration cached and written back before a query. The
candidates' random numbers are drawn before the call, from the env's ``np_random``.
"""

from __future__ import annotations

import math
from typing import Final, NamedTuple

import mujoco
import numpy as np
from numpy.typing import NDArray

from bfr_gym.core.jit import jit
from bfr_gym.envs.mujoco_calls import GeometryCalls
from bfr_gym.envs.obstacles import MAX_OBSTACLES, GeomFields, write_shape
from bfr_gym.robot.ik import IK_WORK_SIZE, solve_ik_into
from bfr_gym.robot.self_motion import walk_self_motion

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: Obstacles per task, uniform in this range (inclusive).
OBSTACLE_COUNT: Final = (1, MAX_OBSTACLES)
#: Characteristic radius of an obstacle [m]: a sphere's radius, a capsule's radius (its half length 1-3 times that),
#: a box's smallest half size (the others up to twice that).
OBSTACLE_SCALE: Final = (0.03, 0.07)
#: Path samples at which configurations are computed and tested, evenly spaced in ``s``.
ROWS: Final = 25
#: The path parameter ``s`` of each row.
PROGRESS: Final = np.linspace(0.0, 1.0, ROWS)
PROGRESS.setflags(write=False)
#: Obstacles sit on the zero policy's links from this share of the path on.
EARLIEST: Final = 0.2
#: An obstacle sits on a link point at least this far from the shoulder and from the TCP [m]: near the shoulder
#: self-motion moves a link too little to dodge, and near the TCP the path pins it.
MIN_SHOULDER_DISTANCE: Final = 0.2
MIN_TCP_DISTANCE: Final = 0.25
#: Smallest distance of every obstacle from every arm geom at the start configuration [m].
START_CLEARANCE: Final = 0.05
#: Free space kept between an obstacle and the region the tool can occupy along the path [m].
TOOL_MARGIN: Final = 0.03
#: Clearance of the witness from every obstacle at every row [m].
WITNESS_CLEARANCE: Final = 0.03
#: Self-motion of the candidate witnesses at the path's start [rad, joint-space arc length], each either way, in
#: the order tried (1 rad one way, the other, then 2 rad), walked in steps of SWIVEL_STEP.
SWIVELS: Final = (1.0, 2.0)
SWIVEL_STEP: Final = 0.5
CANDIDATE_WITNESSES: Final = 2 * len(SWIVELS)
#: Joint limits less this share of each half range bound the witness.
WITNESS_MARGIN: Final = 0.05
#: Share of the path over which a witness swings from the start configuration to its swivel.
RAMP: Final = 0.15
#: Candidate link points drawn per obstacle, and link points tried per obstacle at most.
POINT_DRAWS: Final = 64
PLACEMENT_TRIES: Final = 30
NEWTON_STEPS: Final = 8
CAPSULE: Final = int(mujoco.mjtGeom.mjGEOM_CAPSULE)
BOX: Final = int(mujoco.mjtGeom.mjGEOM_BOX)
#: Uniform numbers per candidate link point (:func:`draw_obstacles`' ``points``): the row, the geom, the place
#: along its axis, the radius, two shape factors, the offset's length.
POINT_UNIFORMS: Final = 7
#: Normal numbers per candidate: the orientation (a normalised 4-D Gaussian) and the offset's direction.
POINT_NORMALS: Final = 7


class Probe(NamedTuple):
    """What the compiled draws act on: MuJoCo's functions, the ``mjModel*`` and the probe's ``mjData*`` addresses,
    and numpy views of the fields they read and write (the probe data's and the model's, in place).

    Attributes:
        calls: :class:`~bfr_gym.envs.mujoco_calls.GeometryCalls`. model, data: The addresses.
        qpos: The probe's joints [rad] (nq,). geom_xpos, geom_xmat: Its geom poses (ngeom, 3), (ngeom, 9).
        site_xpos: Its site positions (nsite, 3). sensordata: Its sensor values (the contact count).
        geoms: The model's geom fields (:class:`~bfr_gym.envs.obstacles.GeomFields`), written for the
            obstacle slots and the tool region.
        fromto, matrix: Scratch for ``mj_geomDistance`` (6,) and ``mju_quat2Mat`` (9,).
    """

    calls: GeometryCalls
    model: int
    data: int
    qpos: FloatArray
    geom_xpos: FloatArray
    geom_xmat: FloatArray
    site_xpos: FloatArray
    sensordata: FloatArray
    geoms: GeomFields
    fromto: FloatArray
    matrix: FloatArray


class Scene(NamedTuple):
    """The robot's side of the draws, fixed per env.

    Attributes:
        chain: The compiled TCP chain (8, 15). lower, upper: Joint limits [rad] (7,); inner_low, inner_high: the
            band the witness must keep to (7,). shoulder: The shoulder centre [m] (3,).
        arm_geoms: Geom ids of the moving bodies (n,); collides: whether each can touch an obstacle (its contact
            filter); half_lengths: half the length of each geom's axis [m] (0 for spheres) (n,).
        slots: The obstacle slots' geom ids (4,); kind_types: MuJoCo's geom type of each kind (3,); region: the tool
            region capsule's geom id; tcp_site: the TCP site's id; contact_index: the contact count's sensor index.
    """

    chain: FloatArray
    lower: FloatArray
    upper: FloatArray
    inner_low: FloatArray
    inner_high: FloatArray
    shoulder: FloatArray
    arm_geoms: IntArray
    collides: NDArray[np.bool_]
    half_lengths: FloatArray
    slots: IntArray
    kind_types: IntArray
    region: int
    tcp_site: int
    contact_index: int


class Placed(NamedTuple):
    """The draws' result: obstacle ``k < count`` is ``kinds[k]`` (an index of
    :data:`bfr_gym.envs.obstacles.KINDS`) with MuJoCo size ``sizes[k]`` [m], centre ``centres[k]`` [m] and orientation
    ``quats[k]`` (w, x, y, z); ``witness`` (ROWS, 7) [rad] is the first candidate witness, in order, that clears
    them all."""

    kinds: IntArray
    sizes: FloatArray
    centres: FloatArray
    quats: FloatArray
    witness: FloatArray


@jit
def _set_pose(probe: Probe, q: FloatArray) -> None:
    """``mj_kinematics`` of the probe at ``q`` [rad] (7,)."""
    probe.qpos[:] = q
    probe.calls.kinematics(probe.model, probe.data)


@jit
def _store_arm(probe: Probe, scene: Scene, xpos: FloatArray, xmat: FloatArray) -> None:
    """Copy the arm geoms' poses of the probe's last kinematics into ``xpos`` (n, 3) and ``xmat`` (n, 9)."""
    for i in range(scene.arm_geoms.shape[0]):
        g = scene.arm_geoms[i]
        xpos[i] = probe.geom_xpos[g]
        xmat[i] = probe.geom_xmat[g]


@jit
def _clear(probe: Probe, scene: Scene, xpos: FloatArray, xmat: FloatArray, geom: int, margin: float) -> bool:
    """Whether every arm geom that can touch ``geom``, posed as in ``xpos``, ``xmat`` (:func:`_store_arm`), is at
    least ``margin`` [m] from it (``mj_geomDistance``)."""
    fromto, centre, reach = probe.fromto.ctypes.data, probe.geom_xpos[geom], probe.geoms.rbound[geom] + margin
    for i in range(scene.arm_geoms.shape[0]):
        if not scene.collides[i]:
            continue
        g = scene.arm_geoms[i]
        d0, d1, d2 = xpos[i, 0] - centre[0], xpos[i, 1] - centre[1], xpos[i, 2] - centre[2]
        if math.sqrt(d0 * d0 + d1 * d1 + d2 * d2) >= reach + probe.geoms.rbound[g]:
            continue  # the bounding spheres are that far apart already
        probe.geom_xpos[g] = xpos[i]
        probe.geom_xmat[g] = xmat[i]
        if probe.calls.geom_distance(probe.model, probe.data, g, geom, margin, fromto) < margin:
            return False
    return True


@jit
def _put(probe: Probe, geom: int, geom_type: int, size: FloatArray, centre: FloatArray, quat: FloatArray) -> None:
    """Write a sphere, capsule or box into ``geom`` of the model (:func:`~bfr_gym.envs.obstacles.write_shape`) and
    its pose into the probe (``mj_kinematics`` would compute the same)."""
    write_shape(probe.geoms, geom, geom_type, size, centre, quat)
    probe.geom_xpos[geom] = centre
    probe.calls.quat_to_matrix(probe.matrix.ctypes.data, probe.geoms.quat[geom].ctypes.data)
    probe.geom_xmat[geom] = probe.matrix


@jit
def _set_region(probe: Probe, scene: Scene, start: FloatArray, end: FloatArray, radius: float) -> None:
    """The tool region: a capsule of ``radius`` [m] about the segment ``start``-``end`` [m] (3,), into its geom."""
    delta = end - start
    length = math.sqrt(delta[0] ** 2 + delta[1] ** 2 + delta[2] ** 2)
    z = delta / length
    # The quaternion turning the capsule's axis (local z) onto the line: half way between them.
    w, x, y = 1.0 + z[2], -z[1], z[0]
    norm = math.sqrt(w * w + x * x + y * y)
    quat = np.array([w / norm, x / norm, y / norm, 0.0]) if norm > 1e-9 else np.array([0.0, 1.0, 0.0, 0.0])
    _put(probe, scene.region, CAPSULE, np.array([radius, 0.5 * length, 0.0]), 0.5 * (start + end), quat)


class _Witnesses(NamedTuple):
    """The candidate witnesses, computed when first needed: ``status`` 0 not yet, 1 valid, -1 not (beyond the
    inner band, or touching something); ``checked``: how many placed obstacles each was tested against (-1: one
    failed); ``rows`` (4, ROWS, 7) and the arm geoms' poses at each row."""

    status: IntArray
    checked: IntArray
    rows: FloatArray
    xpos: FloatArray
    xmat: FloatArray


@jit
def _solve_row(
    chain: FloatArray, positions: FloatArray, quat: FloatArray, start: FloatArray, out: FloatArray, k: int,
    work: FloatArray,
) -> None:  # fmt: skip
    """Row ``k`` of the minimum-norm continuation of the line from ``start`` [rad] (7,) into ``out`` (ROWS, 7): Newton's
    inverse kinematics of pose ``(positions[k], quat)`` from the row before (the first from ``start``), each step
    the minimum-norm one, as :func:`bfr_gym.robot.ik.follow_poses_kernel` does, one row at a time so that a caller
    can stop early."""
    unlimited = np.full(7, np.inf)
    seed = start if k == 0 else out[k - 1]
    solve_ik_into(chain, positions[k], quat, seed, -unlimited, unlimited, 1e-9, NEWTON_STEPS, work, out[k])


@jit
def _make_witness(
    probe: Probe, scene: Scene, witnesses: _Witnesses, j: int, q0: FloatArray, zero: FloatArray,
    positions: FloatArray, quat: FloatArray,
) -> None:  # fmt: skip
    """Candidate witness ``j``: swivel ``SWIVELS[j // 2]``, positive for even ``j``; sets its status."""
    steps = round(SWIVELS[j // 2] / SWIVEL_STEP)
    direction = 1.0 if j % 2 == 0 else -1.0
    walked = walk_self_motion(q0, scene.chain, direction * SWIVEL_STEP, steps)[steps]
    rows, work, swung = witnesses.rows[j], np.empty(IK_WORK_SIZE), np.empty((ROWS, 7))
    witnesses.status[j] = -1
    for k in range(ROWS):  # the minimum-norm continuation from the walked start, until it leaves the band
        _solve_row(scene.chain, positions, quat, walked, swung, k, work)
        weight = min(1.0, PROGRESS[k] / RAMP)
        for i in range(7):
            rows[k, i] = swung[k, i] if weight >= 1.0 else (1.0 - weight) * zero[k, i] + weight * swung[k, i]
            if not scene.inner_low[i] < rows[k, i] < scene.inner_high[i]:
                return
    for k in range(ROWS):  # the witness touches nothing: no self-collision, no floor (the slots are out of contacts)
        _set_pose(probe, rows[k])
        probe.calls.collision(probe.model, probe.data)
        probe.calls.sensor_pos(probe.model, probe.data)
        if probe.sensordata[scene.contact_index] > 0.0:
            return
        _store_arm(probe, scene, witnesses.xpos[j, k], witnesses.xmat[j, k])
    witnesses.status[j] = 1


@jit
def _witness_clears(probe: Probe, scene: Scene, witnesses: _Witnesses, j: int, geom: int, first_row: int) -> bool:
    """Whether witness ``j`` keeps :data:`WITNESS_CLEARANCE` from ``geom`` at every row, ``first_row`` first (the
    likeliest contact)."""
    if not _clear(probe, scene, witnesses.xpos[j, first_row], witnesses.xmat[j, first_row], geom, WITNESS_CLEARANCE):
        return False
    for k in range(ROWS):
        if k != first_row and not _clear(
            probe, scene, witnesses.xpos[j, k], witnesses.xmat[j, k], geom, WITNESS_CLEARANCE
        ):
            return False
    return True


@jit
def draw_obstacles(
    probe: Probe, scene: Scene, q0: FloatArray, start: FloatArray, end: FloatArray, quat: FloatArray,
    region_radius: float, kind_u: FloatArray, points: FloatArray, normals: FloatArray, out: Placed,
) -> tuple[int, int]:  # fmt: skip
    """Obstacles for the line ``start``-``end`` [m] (3,) held at ``quat`` (4,) from the start configuration ``q0``
    [rad] (7,), into ``out``; returns ``(obstacles placed, witness index)``, or where none fits ``(0, reason)``:
    -1 no candidate passed its tests, -2 the zero policy reaches a joint limit before :data:`EARLIEST`, -3 no
    candidate witness stays within the band and touches nothing.

    The random numbers, for ``count`` obstacles: ``kind_u`` (count,) picks each one's kind, and per obstacle and
    candidate link point ``points`` (count, POINT_DRAWS, POINT_UNIFORMS) are uniform in [0, 1) and ``normals``
    (count, POINT_DRAWS, POINT_NORMALS) standard normal. The slots' and the region's geometry is left in the model
    (their contact filters are not touched: the caller places the result).
    """
    positions, zero, work = np.empty((ROWS, 3)), np.empty((ROWS, 7)), np.empty(IK_WORK_SIZE)
    for k in range(ROWS):
        positions[k] = start + PROGRESS[k] * (end - start)
    first = math.ceil(EARLIEST * (ROWS - 1))
    last = ROWS - 1
    for k in range(ROWS):  # the zero policy stops at the first row beyond a joint limit
        _solve_row(scene.chain, positions, quat, q0, zero, k, work)
        if not (np.all(zero[k] > scene.lower) and np.all(zero[k] < scene.upper)):
            last = k - 1
            break
    if last < first:
        return 0, -2
    n = scene.arm_geoms.shape[0]
    witnesses = _Witnesses(
        np.zeros(CANDIDATE_WITNESSES, np.int64), np.zeros(CANDIDATE_WITNESSES, np.int64),
        np.empty((CANDIDATE_WITNESSES, ROWS, 7)), np.empty((CANDIDATE_WITNESSES, ROWS, n, 3)),
        np.empty((CANDIDATE_WITNESSES, ROWS, n, 9)),
    )  # fmt: skip
    _set_region(probe, scene, start, end, region_radius)
    rows = last - first + 1
    centres, axes, tcp = np.empty((rows, n, 3)), np.empty((rows, n, 3)), np.empty((rows, 3))
    xmat = np.empty((n, 9))
    for k in range(rows):
        _set_pose(probe, zero[first + k])
        _store_arm(probe, scene, centres[k], xmat)
        for i in range(n):
            axes[k, i, 0], axes[k, i, 1], axes[k, i, 2] = xmat[i, 2], xmat[i, 5], xmat[i, 8]
        tcp[k] = probe.site_xpos[scene.tcp_site]
    start_xpos, start_xmat = np.empty((n, 3)), np.empty((n, 9))
    _set_pose(probe, q0)
    _store_arm(probe, scene, start_xpos, start_xmat)
    count = points.shape[0]
    placed, chosen = 0, -1
    size, centre, orientation = np.empty(3), np.empty(3), np.empty(4)
    for o in range(count):
        slot, kind = scene.slots[placed], int(kind_u[o] * scene.kind_types.shape[0])
        geom_type, tries, found = scene.kind_types[kind], 0, -1
        for t in range(POINT_DRAWS):
            u, z = points[o, t], normals[o, t]
            row, geom = int(u[0] * rows), int(u[1] * n)
            point = centres[row, geom] + (2.0 * u[2] - 1.0) * scene.half_lengths[geom] * axes[row, geom]
            if np.linalg.norm(point - scene.shoulder) < MIN_SHOULDER_DISTANCE:
                continue
            if np.linalg.norm(point - tcp[row]) < MIN_TCP_DISTANCE:
                continue
            tries += 1
            if tries > PLACEMENT_TRIES:
                break
            r = OBSTACLE_SCALE[0] + (OBSTACLE_SCALE[1] - OBSTACLE_SCALE[0]) * u[3]
            size[0], size[1], size[2] = r, 0.0, 0.0
            if geom_type == CAPSULE:
                size[1] = r * (1.0 + 2.0 * u[4])
            elif geom_type == BOX:
                size[1], size[2] = r * (1.0 + u[4]), r * (1.0 + u[5])
            orientation[:] = z[:4] / np.linalg.norm(z[:4])
            centre[:] = point + z[4:] * (u[6] * r / np.linalg.norm(z[4:]))
            _put(probe, slot, geom_type, size, centre, orientation)
            region = probe.calls.geom_distance(
                probe.model, probe.data, slot, scene.region, TOOL_MARGIN, probe.fromto.ctypes.data
            )
            if region < TOOL_MARGIN:
                continue
            if not _clear(probe, scene, start_xpos, start_xmat, slot, START_CLEARANCE):
                continue
            for j in range(CANDIDATE_WITNESSES):  # the first witness, in order, that clears all so far and this one
                if witnesses.status[j] == 0:
                    _make_witness(probe, scene, witnesses, j, q0, zero, positions, quat)
                if witnesses.status[j] < 0 or witnesses.checked[j] < 0:
                    continue
                for p in range(witnesses.checked[j], placed):  # bring it up to the obstacles placed so far
                    if not _witness_clears(probe, scene, witnesses, j, scene.slots[p], 0):
                        witnesses.checked[j] = -1
                        break
                if witnesses.checked[j] < 0:
                    continue
                witnesses.checked[j] = placed
                if _witness_clears(probe, scene, witnesses, j, slot, first + row):
                    found = j
                    break
            if found >= 0:
                break
            if np.all(witnesses.status < 0):
                return 0, -3
        if found < 0:
            continue
        out.kinds[placed], out.sizes[placed], out.centres[placed] = kind, size, centre
        out.quats[placed] = orientation
        witnesses.checked[found] = placed + 1
        placed, chosen = placed + 1, found
    if placed > 0:
        out.witness[:] = witnesses.rows[chosen]
    return placed, chosen
