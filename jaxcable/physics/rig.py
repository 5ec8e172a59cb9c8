"""The set-up of a virtual test: what the data acquisition records and how the cable is held.

`Rig` is a small option object, validated when it is built (one-line ValueErrors naming the field), that
replaces the duration / sample rate / sensors / end condition arguments of every time-response function.
All its fields set shapes or code paths and are static; the sensor positions are passed to compiled
programs as values.
"""

from __future__ import annotations

import math

import equinox as eqx
import jax
import numpy as np

from .cable import Cable
from .model import check_end_condition

__all__ = ["Rig", "LoadCell", "paper_sensors_m", "check_position", "MIN_SAMPLES", "DIRECTIONS", "direction_vector"]

MIN_SAMPLES = 8  # fewest samples a record may hold

#: Named directions (x along the span, y up, z across the line): a hammer's push, a sensor's axis.
DIRECTIONS = {"vertical": (0.0, 1.0, 0.0), "horizontal": (0.0, 0.0, 1.0), "axial": (1.0, 0.0, 0.0),
              "oblique": (0.0, 2.0**-0.5, 2.0**-0.5)}


def direction_vector(name: str, value) -> tuple[float, float, float]:
    """The unit vector of ``value``: a name of `DIRECTIONS` or three numbers (x, y, z), normalised; a
    one-line ValueError naming ``name`` for an unknown name, a wrong length, a non-finite or a zero-length
    vector."""
    if isinstance(value, str):
        if value not in DIRECTIONS:
            raise ValueError(f"{name}={value!r} is invalid: use {', '.join(DIRECTIONS)} or three numbers x,y,z")
        return DIRECTIONS[value]
    vector = np.asarray(value, dtype=float).reshape(-1)
    norm = float(np.linalg.norm(vector)) if vector.size == 3 and np.all(np.isfinite(vector)) else 0.0
    if vector.size != 3 or not np.isfinite(norm) or norm == 0.0:
        raise ValueError(f"{name}={tuple(np.asarray(value, dtype=float).reshape(-1).tolist())!r} is invalid: "
                         "give a finite direction (x, y, z) of nonzero length")
    return tuple(float(c) for c in vector / norm)


def _finite(x) -> jax.Array:
    import jax.numpy as jnp

    return jnp.asarray(x, dtype=jnp.float64)


class LoadCell(eqx.Module):
    """The calibration of the load cell that reads the pre-tension: the force the cable really carries is
    ``scale * reading_n + offset_n`` [N].  A calibration against measured modes fits it (the
    ``tension_scale`` and ``tension_offset_n`` parameters); the ideal cell is ``LoadCell()``.

    Both fields are traced float64 (sweepable, differentiable); construction validates them: ``scale``
    positive and finite, ``offset_n`` finite (one-line ValueError naming the field)."""

    scale: jax.Array = eqx.field(converter=_finite, default=1.0)
    offset_n: jax.Array = eqx.field(converter=_finite, default=0.0)

    def __check_init__(self):
        for name, positive in (("scale", True), ("offset_n", False)):
            value = getattr(self, name)
            if isinstance(value, jax.core.Tracer):
                continue
            arr = np.asarray(value)
            bad = ~np.isfinite(arr) | ((arr <= 0) if positive else np.zeros(arr.shape, bool))
            if np.any(bad):
                need = "a positive finite number" if positive else "a finite number"
                raise ValueError(f"load_cell.{name}={float(arr[bad].flat[0])!r} is invalid: it must be {need}")

    def cable_tension_n(self, reading_n):
        """The tension the cable carries [N] when the cell reads ``reading_n`` [N] (any shape)."""
        return self.scale * reading_n + self.offset_n

    def reading_n(self, cable_tension_n):
        """What the cell reads [N] when the cable carries ``cable_tension_n`` [N]: `cable_tension_n`'s inverse."""
        return (cable_tension_n - self.offset_n) / self.scale


def paper_sensors_m(cable: Cable) -> np.ndarray:
    """The paper's accelerometer positions as arclengths from the left support [m]: midspan (which is
    also 1.8 m from the right end of the 3.6 m cable) and 0.3 m from the right end."""
    span = float(np.asarray(cable.span_m))
    return np.array([0.5 * span, span - 0.3])


def check_position(name: str, arclength_m, cable: Cable) -> None:
    """Raise ValueError (before tracing) unless ``0 <= arclength_m <= span``."""
    if isinstance(arclength_m, jax.core.Tracer) or isinstance(cable.span_m, jax.core.Tracer):
        return
    s = np.atleast_1d(np.asarray(arclength_m, dtype=float))
    span = float(np.max(np.asarray(cable.span_m)))
    bad = ~np.isfinite(s) | (s < 0) | (s > span)
    if np.any(bad):
        raise ValueError(f"{name}={float(s[bad][0])!r} is invalid: it must lie on the cable, in [0, {span:g}] m")


def _sensors(value):
    return None if value is None else tuple(float(s) for s in np.atleast_1d(np.asarray(value, dtype=float)))


def _directions(value):
    """A tuple of unit 3-tuples from one name / vector or a sequence of them (validated here: one-line
    ValueError naming ``sensor_directions``)."""
    if isinstance(value, str) or (np.ndim(value) == 1 and len(value) == 3 and not isinstance(value[0], str)):
        value = (value,)
    if len(value) == 0:
        raise ValueError("sensor_directions=() is invalid: give one or more directions")
    return tuple(direction_vector("sensor direction", v) for v in value)


class Rig(eqx.Module):
    """A virtual test set-up.

    Attributes:
        duration_s: record length [s]; the record holds ``round(duration * rate) + 1`` samples (>= 8).
        sample_rate_hz: sampling rate [Hz].
        sensors_m: sensor positions as arclengths from the left support [m]; None: `paper_sensors_m`.
        end_condition: how the ends are held, one of `physics.model.END_CONDITIONS` (default pinned).
        sensor_directions: what each sensor reads, one or more names of `DIRECTIONS` (``"vertical"``,
            ``"horizontal"`` across the line, ``"oblique"``, ``"axial"``) or vectors (x, y, z); default
            vertical.  Every sensor reads every direction: the channels are (sensor, direction) pairs,
            sensor by sensor (`channels`).
    """

    duration_s: float = eqx.field(static=True, default=2.0, converter=float)
    sample_rate_hz: float = eqx.field(static=True, default=1000.0, converter=float)
    sensors_m: tuple | None = eqx.field(static=True, default=None, converter=_sensors)
    end_condition: str = eqx.field(static=True, default="pinned")
    sensor_directions: tuple = eqx.field(static=True, default="vertical", converter=_directions)

    def __check_init__(self):
        if not (math.isfinite(self.sample_rate_hz) and self.sample_rate_hz > 0):
            raise ValueError(f"sample_rate_hz={self.sample_rate_hz!r} is invalid: it must be a positive number")
        if not (math.isfinite(self.duration_s) and self.duration_s > 0):
            raise ValueError(f"duration_s={self.duration_s!r} is invalid: it must be a positive number of seconds")
        if self.sample_count < MIN_SAMPLES:
            raise ValueError(f"duration_s={self.duration_s!r} is invalid: it holds fewer than {MIN_SAMPLES} samples "
                             f"at {self.sample_rate_hz:g} Hz")
        check_end_condition(self.end_condition)
        if self.sensors_m is not None and (not self.sensors_m or not all(map(math.isfinite, self.sensors_m))):
            raise ValueError(f"sensors_m={self.sensors_m!r} is invalid: give one or more finite arclengths [m]")

    @property
    def sample_count(self) -> int:
        return int(round(self.duration_s * self.sample_rate_hz)) + 1

    @property
    def sample_interval_s(self) -> float:
        return 1.0 / self.sample_rate_hz

    def sensors(self, cable: Cable) -> np.ndarray:
        """Sensor arclengths ``(k,)`` [m] on ``cable``; ValueError for one off the cable."""
        sensors = paper_sensors_m(cable) if self.sensors_m is None else np.asarray(self.sensors_m)
        check_position("sensor position_m", sensors, cable)
        return sensors

    def channels(self, cable: Cable) -> tuple[np.ndarray, np.ndarray]:
        """The recorded channels: arclengths ``(c,)`` [m] and unit directions ``(c, 3)``, each sensor with
        each of ``sensor_directions`` in turn (``c = sensors x directions``)."""
        sensors = self.sensors(cable)
        directions = np.asarray(self.sensor_directions, dtype=float)
        return np.repeat(sensors, len(directions)), np.tile(directions, (len(sensors), 1))

    @property
    def out_of_plane(self) -> bool:
        """True when a sensor direction has a component across the line (z): only the 3-D model reads it."""
        return any(abs(d[2]) > 0.0 for d in self.sensor_directions)
