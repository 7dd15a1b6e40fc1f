"""MuJoCo's C functions for compiled code, and a contact count that compiled code can read.

The dynamic plant runs an agent period (20 control steps of two physics steps each) in one compiled call
(:mod:`bfr_gym.envs.dynamic_step`): numba calls ``mj_step``, ``mj_forward`` and ``mj_inverse`` of the library that
the ``mujoco`` package loads itself, through ``ctypes``, on the ``mjModel*`` and ``mjData*`` behind the Python
objects (their ``_address``); the arrays it reads and writes are the objects' own numpy views of ``qpos``,
``ctrl`` and the others. The functions are passed to the compiled code as arguments, so their addresses are not
baked into numba's on-disk cache. The number of contacts (``mjData.ncon``, which has no array view) comes from a
MuJoCo contact sensor that matches every contact (:data:`CONTACT_SENSOR`, ``data="found"``), computed by
``mj_forward``.
"""

from __future__ import annotations

import ctypes
import functools
import glob
import os
from typing import Any, Final, NamedTuple

import mujoco

from bfr_gym.errors import ConfigurationError

#: Name of the sensor counting the contacts (added to every env's model by :func:`add_contact_count`).
CONTACT_SENSOR: Final = "bfr_gym_contacts"
#: The contact sensor's ``intprm``: data ``found`` (bit 0), no reduction, one slot.
_FOUND: Final = (1, 0, 1)


def _library() -> ctypes.CDLL:
    """The MuJoCo library in the ``mujoco`` package's folder (the one its bindings use)."""
    folder = os.path.dirname(mujoco.__file__)
    for pattern in ("libmujoco.so*", "libmujoco*.dylib", "mujoco*.dll"):
        found = sorted(glob.glob(os.path.join(folder, pattern)))
        if found:
            return ctypes.CDLL(found[0])
    raise ConfigurationError(f"MuJoCo's library was not found in {folder} (looked for libmujoco.so*, .dylib, .dll)")


def _function(library: ctypes.CDLL, name: str) -> Any:
    """``void name(const mjModel*, mjData*)`` (a ctypes function, which numba calls from compiled code)."""
    function = getattr(library, name)
    function.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
    function.restype = None
    return function


@functools.cache
def c_functions() -> tuple[Any, Any, Any]:
    """``(mj_step, mj_forward, mj_inverse)`` as numba calls them (``fn(model._address, data._address)``); the library
    is loaded on the first call, so that a platform where it is not found still runs the kinematic plant.

    Raises:
        ConfigurationError: if MuJoCo's library is not in the ``mujoco`` package's folder.
    """
    library = _library()
    return _function(library, "mj_step"), _function(library, "mj_forward"), _function(library, "mj_inverse")


class GeometryCalls(NamedTuple):
    """MuJoCo's geometry queries as numba calls them: ``kinematics``, ``collision`` and ``sensor_pos`` are
    ``fn(model, data)`` (``mj_kinematics``, ``mj_collision``, ``mj_sensorPos``, which computes the contact count
    of :data:`CONTACT_SENSOR`); ``geom_distance(model, data, geom1, geom2, distmax, fromto)`` is
    ``mj_geomDistance`` (``fromto``: the address of 6 doubles); ``quat_to_matrix(matrix, quat)`` is
    ``mju_quat2Mat`` on the addresses of 9 and 4 doubles."""

    kinematics: Any
    collision: Any
    sensor_pos: Any
    geom_distance: Any
    quat_to_matrix: Any


@functools.cache
def geometry_calls() -> GeometryCalls:
    """:class:`GeometryCalls` from MuJoCo's library (loaded on the first call, as :func:`c_functions`).

    Raises:
        ConfigurationError: if MuJoCo's library is not in the ``mujoco`` package's folder.
    """
    library = _library()
    distance = library.mj_geomDistance
    distance.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int, ctypes.c_int, ctypes.c_double, ctypes.c_void_p]
    distance.restype = ctypes.c_double
    to_matrix = library.mju_quat2Mat
    to_matrix.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
    to_matrix.restype = None
    kinematics, collision, sensor_pos = (
        _function(library, name) for name in ("mj_kinematics", "mj_collision", "mj_sensorPos")
    )
    return GeometryCalls(kinematics, collision, sensor_pos, distance, to_matrix)


def add_contact_count(spec: mujoco.MjSpec) -> None:
    """Add :data:`CONTACT_SENSOR` to ``spec``: one sensor value, the number of contacts MuJoCo found (no matching
    criteria: every contact), updated by ``mj_forward`` and ``mj_step``."""
    sensor = spec.add_sensor(name=CONTACT_SENSOR, type=mujoco.mjtSensor.mjSENS_CONTACT)
    sensor.intprm[: len(_FOUND)] = _FOUND


def with_contact_count(mjcf: str) -> mujoco.MjModel:
    """The model of the MJCF text ``mjcf`` with :data:`CONTACT_SENSOR` added (the env's model, and what
    :class:`~bfr_gym.envs.plant.DynamicPlant` needs)."""
    spec = mujoco.MjSpec.from_string(mjcf)
    add_contact_count(spec)
    model: mujoco.MjModel = spec.compile()
    return model


def contact_count_index(model: mujoco.MjModel) -> int:
    """Where :data:`CONTACT_SENSOR`'s value is in ``data.sensordata``.

    Raises:
        ConfigurationError: if ``model`` has no such sensor (it was not built by :func:`add_contact_count`).
    """
    try:
        sensor = model.sensor(CONTACT_SENSOR)
    except KeyError as exc:
        raise ConfigurationError(f"the model has no {CONTACT_SENSOR!r} sensor (add_contact_count)") from exc
    return int(model.sensor_adr[sensor.id])


__all__ = [
    "CONTACT_SENSOR",
    "GeometryCalls",
    "add_contact_count",
    "c_functions",
    "contact_count_index",
    "geometry_calls",
    "with_contact_count",
]
