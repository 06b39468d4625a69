"""Sensor models: what the world measures for an agent at a tick, from the ground truth.

Each model reads for a group of agents at once (the readers: the agents woken at this tick
whose behaviour needs the sensor) and fills fields of their :class:`bus.messages.Sense`. Noise
comes from the world's RNG in one fixed-shape draw per model and tick, in reader order.

- ``odometry``: the executed ``(v, omega)`` of the last step + N(0, speed_noise),
  N(0, turn_noise) (the reader's ``Robot`` noises); for a ``quadrotor`` body its inputs as flown
  ``(phi, theta, r)`` + noise (:func:`quadrotor_odometry`); none at an agent's first tick.
- ``bearings``: the bearing (reader frame, counter-clockwise) to every beacon within
  ``sensors.range`` and ``|bearing| <= sensors.fov / 2`` whose sight line no ``sensors.occluders``
  polygon blocks, + N(0, sensors.bearing_var), sorted by beacon id; a beacon does not see itself.
- ``pose``: the true pose (a perfect positioning sensor, for runs without localization error).
- ``density``: with a ``[coverage]`` table, the event density R(x, t) (t = tick x dt) at the
  free grid cells within D + ``sensing_margin(grid)`` of the reader's TRUE position, exactly
  :func:`agents.coverage.robot.sense`'s reading, in ``readings["density"] = {"cells": <base64
  of int32 little-endian>, "values": <base64 of float64 little-endian>}`` (a few hundred cells a
  tick: packed, a third of the JSON lists' size and no number parsing; :func:`density_of_reading`
  unpacks it); no noise, no RNG draw (nothing without a ``[coverage]`` table).
"""

from __future__ import annotations

import base64
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from beaconswarm.agents.localization import bearings_to, occlusion, quadrotor, wrap_angle
from beaconswarm.bus.messages import Bearing


def read_odometry(world: Any, readers: Sequence[int]) -> list[dict[str, Any]]:
    """``odometry`` of each reader (indices into ``world.ids``)."""
    noise = world.rng.standard_normal((len(readers), 2))
    flying = [k for k, i in enumerate(readers) if world.agents[world.ids[i]].body == "quadrotor"]
    # the quadrotors' third input takes a draw of its own, after the others': without one the
    # stream is what it always was
    tilt = dict(zip(flying, world.rng.standard_normal(len(flying)).tolist())) if flying else {}
    out = []
    for k, i in enumerate(readers):
        agent = world.agents[world.ids[i]]
        if world.tick <= agent.joined:
            out.append({})
            continue
        spec = agent.spec
        if k in tilt:
            out.append({"odometry": quadrotor_odometry(world.executed[i], spec, (noise[k, 0], tilt[k], noise[k, 1]))})
            continue
        v, omega = world.executed[i][:2]
        out.append({"odometry": (
            float(v + noise[k, 0] * math.sqrt(getattr(spec, "speed_noise", 0.0))),
            float(omega + noise[k, 1] * math.sqrt(getattr(spec, "turn_noise", 0.0))),
        )})
    return out


def quadrotor_odometry(flown: Sequence[float], spec: Any, noise: Sequence[float]) -> tuple[float, float, float]:
    """A quadrotor's measured inputs (phi, theta, r): the inputs as flown + N(0, tilt variance)
    on roll and pitch and N(0, yaw rate variance) on r (the robot's ``tilt_noise`` and
    ``yaw_rate_noise``; :data:`agents.localization.quadrotor.TILT_VAR` / ``YAW_RATE_VAR`` if unset)."""
    tilt = spec.tilt_noise if spec.tilt_noise is not None else quadrotor.TILT_VAR
    yaw = spec.yaw_rate_noise if spec.yaw_rate_noise is not None else quadrotor.YAW_RATE_VAR
    return (float(flown[0] + noise[0] * math.sqrt(tilt)), float(flown[1] + noise[1] * math.sqrt(tilt)),
            float(flown[2] + noise[2] * math.sqrt(yaw)))


def read_bearings(world: Any, readers: Sequence[int]) -> list[dict[str, Any]]:
    """``bearings`` of each reader to the beacons (``world.landmarks()``)."""
    sensors = world.scenario.sensors
    landmarks = world.landmarks()
    ids = [world.ids[j] for j in landmarks]
    poses = world.poses[list(readers)] if len(readers) else np.zeros((0, 3))
    marks = world.poses[landmarks, :2] if len(landmarks) else np.zeros((0, 2))
    n, m = len(readers), len(landmarks)
    true = bearings_to(poses, np.broadcast_to(marks, (n, m, 2)))
    distances = np.hypot(marks[None, :, 0] - poses[:, None, 0], marks[None, :, 1] - poses[:, None, 1])
    visible = (distances <= sensors.range) & (np.abs(true) <= sensors.fov / 2.0 + 1e-12)
    if n and m:
        visible &= np.asarray(readers)[:, None] != np.asarray(landmarks)[None, :]
        if world.occluders is not None:  # the noise draw below keeps its shape: the stream is unchanged
            visible &= occlusion.visible(poses[:, :2], marks, world.occluders)
    measured = wrap_angle(true + world.rng.standard_normal((n, m)) * math.sqrt(sensors.bearing_var))
    # The draw is in landmark order; the readings are reported in beacon-id order.
    order = np.array(sorted(range(m), key=lambda j: ids[j]), dtype=np.int64)
    sorted_ids = [ids[j] for j in order]
    measured, visible = measured[:, order], visible[:, order]
    out = []
    for k in range(n):
        seen = np.flatnonzero(visible[k])
        angles = measured[k, seen].tolist()
        out.append({"bearings": [Bearing(beacon=sorted_ids[j], angle=a) for j, a in zip(seen.tolist(), angles)]})
    return out


def read_pose(world: Any, readers: Sequence[int]) -> list[dict[str, Any]]:
    """``pose``: the true pose of each reader."""
    return [{"pose": tuple(float(c) for c in world.poses[i])} for i in readers]


def read_density(world: Any, readers: Sequence[int]) -> list[dict[str, Any]]:
    """``readings["density"]`` of each reader: ``cells`` (flat grid indices) and ``values`` (R there)."""
    if world.scenario.coverage is None:
        return [{} for _ in readers]
    from beaconswarm.agents.coverage.robot import sensing_margin
    from beaconswarm.agents.scenario.coverage import setup as coverage_setup

    setup = coverage_setup(world.scenario)
    grid = setup.grid
    radius = setup.params.sensing.radius + sensing_margin(grid)
    t = world.tick * world.scenario.dt
    out = []
    for i in readers:
        cells = grid.cells_within(world.poses[i, :2], radius)
        values = setup.density(grid.centres[cells], t)
        out.append({"readings": {"density": density_reading(cells, values)}})
    return out


def density_reading(cells: np.ndarray, values: np.ndarray) -> dict[str, str]:
    """The ``density`` reading of grid ``cells`` (K,) with R ``values`` (K,), packed (module doc)."""
    return {
        "cells": base64.b64encode(np.ascontiguousarray(cells, dtype="<i4").tobytes()).decode("ascii"),
        "values": base64.b64encode(np.ascontiguousarray(values, dtype="<f8").tobytes()).decode("ascii"),
    }


def density_of_reading(reading: dict[str, Any] | None) -> tuple[np.ndarray, np.ndarray]:
    """``(cells (K,) int64, values (K,) float)`` of a ``density`` reading (empty if none);
    ``ValueError`` for a malformed one."""
    if not reading:
        return np.zeros(0, dtype=np.int64), np.zeros(0)
    try:
        cells = np.frombuffer(base64.b64decode(reading["cells"], validate=True), dtype="<i4").astype(np.int64)
        values = np.frombuffer(base64.b64decode(reading["values"], validate=True), dtype="<f8").astype(float)
    except (KeyError, TypeError, ValueError) as exc:
        raise ValueError(f"malformed density reading: {exc}") from None
    if cells.shape != values.shape:
        raise ValueError(f"density reading has {len(cells)} cells but {len(values)} values")
    return cells, values


#: Sensor model name -> read function, in the order the world reads them (the order of the RNG
#: draws): the built-in ones, then those registered by plug-ins.
MODELS = {
    "odometry": read_odometry,
    "bearings": read_bearings,
    "pose": read_pose,
    "density": read_density,
}


def register(name: str, read: Any) -> None:
    """Add a plug-in sensor model: ``read(world, readers) -> [value per reader]`` (JSON-ready
    values; the world's RNG for noise), reported in ``Sense.readings[name]``."""
    if name in MODELS:
        raise ValueError(f"sensor model {name!r} exists already")

    def fields(world: Any, readers: Sequence[int]) -> list[dict[str, Any]]:
        return [{"readings": {name: value}} for value in read(world, readers)]

    MODELS[name] = fields
