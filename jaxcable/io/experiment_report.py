"""``jaxcable simulate`` and ``jaxcable modaltest``: run a virtual experiment, build the JSON object, write
the CSV / PNG files (all computed first, then written atomically together).

JSON of ``jaxcable simulate --json``::

    {"tension_n" (= "load_cell_reading_n", the reading), "cable_tension_n", "segments",
     "method": "nonlinear" | "linear", "chain_model": "planar" | "3d",
     "integrator": "generalised-alpha" | "exponential" | null (linear), "excitation": {..., "direction": [3]},
     "sample_rate_hz", "duration_s", "ok", "wall_time_s",
     "time_s": [T], "force_n": [T], "load_cell_n": [T] (the cable tension at the load cell),
     "load_cell_reading_record_n": [T] (what the load cell reads of it), "model_frequency_hz": [6 lowest
     in-plane modes],
     "model_out_of_plane_frequency_hz": [6 lowest out-of-plane modes]  (3-D only),
     "sensors": [{"position_m", "from_right_m", "direction": [x, y, z], "direction_name",
                  "displacement_m": [T], "velocity_m_s": [T], "acceleration_m_s2": [T]}, ...]}
                  (one entry per channel: each sensor position with each direction)

JSON of ``jaxcable modaltest --json``::

    {"tension_n", "segments", "method", "chain_model", "integrator", "excitation", "band_hz", "window_decay_1_s",
     "wall_time_s", "sensors_m": [k], "channels": [{"position_m", "direction_name"}, ...] (the in-plane fit's),
     "identified": [{"frequency_hz", "damping_ratio", "support", "shape_at_sensors": [k],
                     "combination": null | "f2 - f1" (a combination tone of model modes, not a mode)}],
     "model": [{"frequency_hz", "damping_ratio", "kind", "identified_hz", "identified_damping_ratio",
                "frequency_error", "damping_error"}],
     "stabilisation": {"orders": [P], "poles": [[order, frequency_hz, damping_ratio, status], ...]},
     "combination_tones": [{"frequency_hz", "combination": "f2 - f1", "stable_orders"}],  (stable columns at
                     sums / differences of model frequencies: a nonlinear test's tones, not modes)
     "frf": {"frequency_hz": [F], "accelerance_real_m_s2_n": [F][k], "accelerance_imag_m_s2_n": [F][k],
             "coherence": [F][k]},                     (H1 accelerance in the band, per sensor)
     "out_of_plane": null | {"channels", "identified", "model", "stabilisation", "combination_tones"}}
                     (3-D: the out-of-plane family, identified from the horizontal channels alone; the
                     top-level keys are then the in-plane family's, from the vertical channels)

``status`` is 0 (new), 1 (frequency stable) or 2 (frequency and damping stable); errors are relative.
"""

from __future__ import annotations

import time
from typing import NamedTuple

import numpy as np

from ..physics.cable import Cable
from ..physics.chains import PLANAR, Chain
from ..physics.rig import Rig
from ..solvers.dynamics import LinearResponse
from ..solvers.integrators import integrator_name
from ..solvers.modal import KIND_NAMES
from .files import csv_text, json_ready, write_atomically

__all__ = ["Experiment", "hammer_excitation", "release_excitation", "run_simulate", "run_modaltest",
           "PAPER_HAMMER_FRACTION"]

_MODEL_MODES = 6  # model frequencies a simulation reports (markers on its spectrum)

#: The paper's hammer point as a fraction of the span: the centre of segment 7 of 30, 0.78 m along the
#: 3.6 m cable.  The default hammer sits there by arclength whatever the segment count.
PAPER_HAMMER_FRACTION = 6.5 / 30


def hammer_excitation(cable: Cable, segments: int, segment=None, position_m=None, peak_n=None, impulse_n_s=None,
                      duration_s=0.003, direction="vertical"):
    """The `Hammer` the options describe (`jaxcable.hammer`; by default at the paper's hammer point,
    `PAPER_HAMMER_FRACTION` of the span) and its JSON description."""
    from ..solvers.loads import hammer

    if segment is None and position_m is None:
        position_m = PAPER_HAMMER_FRACTION * float(np.asarray(cable.span_m))
    exc = hammer(cable, segments, segment, position_m, peak_n, impulse_n_s, duration_s, direction)
    return exc, {"kind": "hammer", "position_m": float(exc.arclength_m), "segment": segment,
                 "peak_n": float(exc.peak_n), "duration_s": float(exc.duration_s),
                 "impulse_n_s": float(exc.impulse_n_s), "direction": [float(c) for c in np.asarray(exc.direction)],
                 "direction_name": direction_name(np.asarray(exc.direction))}


def release_excitation(cable: Cable, mass_kg: float, position_m=None):
    """The `Release` of a weight of ``mass_kg`` [kg] cut at ``position_m`` [m] (`jaxcable.release`) and
    its JSON description."""
    from ..solvers.loads import release

    exc = release(cable, mass_kg, position_m)
    return exc, {"kind": "release", "mass_kg": float(exc.mass_kg), "position_m": float(exc.arclength_m)}


def direction_name(direction) -> str:
    """The name of a unit direction (a key of `DIRECTIONS`, or ``"x,y,z"`` to 4 digits)."""
    from ..physics.rig import DIRECTIONS

    for name, vector in DIRECTIONS.items():
        if np.allclose(direction, vector, rtol=0.0, atol=1e-12):
            return name
    return ",".join(f"{c:.4g}" for c in np.asarray(direction, dtype=float))


def _sensor_json(response, span):
    out = []
    directions = np.asarray(response.directions)
    for i, s in enumerate(np.asarray(response.positions_m)):
        out.append({
            "position_m": float(s),
            "from_right_m": float(span - s),
            "direction": [float(c) for c in directions[i]],
            "direction_name": direction_name(directions[i]),
            "displacement_m": np.asarray(response.displacement_m[:, i]),
            "velocity_m_s": np.asarray(response.velocity_m_s[:, i]),
            "acceleration_m_s2": np.asarray(response.acceleration_m_s2[:, i]),
        })
    return out


def _response_csv(response, directions_per_sensor: int = 1) -> str:
    """The signals as CSV: one column per channel and signal, ``sensor<j>_<signal>`` for a rig that reads
    vertically only, else ``sensor<j>_<direction>_<signal>``."""
    k = response.positions_m.shape[0]
    header = ["time_s", "force_n", "load_cell_n"]
    columns = [response.time_s, response.force_n, response.load_cell_n]
    directions = np.asarray(response.directions)
    vertical_only = all(direction_name(d) == "vertical" for d in directions)
    for i in range(k):
        name = f"sensor{i // directions_per_sensor + 1}"
        if not vertical_only:
            name += "_" + direction_name(directions[i]).replace(",", "_")
        header += [f"{name}_displacement_m", f"{name}_velocity_m_s", f"{name}_acceleration_m_s2"]
        columns += [response.displacement_m[:, i], response.velocity_m_s[:, i], response.acceleration_m_s2[:, i]]
    table = np.stack([np.asarray(c) for c in columns], axis=1)
    return csv_text(header, [[f"{v:.10g}" for v in row] for row in table])


def simulation_failure(tension_n: float, equilibrium_converged: bool, description: dict, rig: Rig, solver) -> str:
    """Which solver failed and what it was given, for a time response whose ``ok`` flag is False."""
    if not equilibrium_converged:
        return (f"tension={tension_n!r} is invalid here: the equilibrium (Newton on the load-cell tension) did not "
                "converge, so there is no state to simulate from")
    if description["kind"] == "release":
        load = f"a {description['mass_kg']:g} kg weight released at {description['position_m']:.3f} m"
    else:
        load = (f"a {description['peak_n']:g} N, {1e3 * description['duration_s']:g} ms hammer at "
                f"{description['position_m']:.3f} m")
    method = ("the linearised response (modal superposition)" if isinstance(solver, LinearResponse)
              else f"the {integrator_name(solver)} integrator")
    return (f"tension={tension_n!r}: {method} failed on a {rig.duration_s:g} s record at {rig.sample_rate_hz:g} Hz "
            f"with {load} (a Newton step did not converge or the state became non-finite)")


class Experiment(NamedTuple):
    """One virtual test as the CLI describes it, built once from its options (each part validated where it
    was built): the cable at ``tension_n`` [N] cut into ``segments``, the `Hammer` or `Release`
    ``excitation`` and its JSON ``description`` (`hammer_excitation`, `release_excitation`), the `Rig`,
    the solver instance (an integrator or `LinearResponse`), the `Chain` and the figures' title."""

    cable: Cable
    tension_n: float
    segments: int
    excitation: object
    description: dict
    rig: Rig
    solver: object
    chain: Chain = PLANAR
    title: str = ""


def run_simulate(experiment: Experiment, plot_path=None, csv_path=None, progress=None) -> dict:
    """Run `time_response` of ``experiment`` and return the ``simulate`` JSON object; write the optional
    files (CSV signals, PNG figure)."""
    from ..analyses.experiment import prepare_test, run_test
    from ..analyses.solve import solve_modes
    from ..analyses.spatial import solve_spatial_modes

    cable, tension_n, segments, excitation, description, rig, solver, chain, title = experiment
    test = prepare_test(cable, tension_n, excitation, segments, rig, solver, chain)
    linear = test.linear
    duration_s, sample_rate_hz, end_condition = rig.duration_s, rig.sample_rate_hz, rig.end_condition
    start = time.perf_counter()
    if progress:
        progress(f"simulating {duration_s:g} s at {tension_n:g} N ({'linear' if linear else integrator_name(solver)}; "
                 "the first call compiles, ~10 s)")
    response, _ = run_test(test, cable, tension_n, excitation)  # validated once, before any progress line
    # the model frequencies for the figure and the JSON: their own (small) program, shared by every record
    # length and excitation, rather than a modal solve compiled into each simulation program
    count = min(_MODEL_MODES, segments - 1)
    out_of_plane = None
    if chain.out_of_plane:
        solved = solve_spatial_modes(cable, tension_n, segments, count, 0, rig.end_condition)
        out_of_plane = solved.out_of_plane
        solved_modes = solved.in_plane
    else:
        solved = solve_modes(cable, tension_n, segments, count, rig.end_condition)
        solved_modes = solved.modes
    if not bool(response.ok):
        raise ValueError(simulation_failure(tension_n, bool(solved.equilibrium.converged), description, rig, solver))
    wall = time.perf_counter() - start
    span = float(np.asarray(cable.span_m))
    out = {
        "tension_n": float(tension_n), "segments": segments, "end_condition": end_condition,
        "method": "linear" if linear else "nonlinear", "chain_model": chain.name,
        "integrator": None if linear else integrator_name(solver),
        "excitation": description, "sample_rate_hz": float(sample_rate_hz), "duration_s": float(duration_s),
        "ok": bool(response.ok), "wall_time_s": wall,
        "time_s": np.asarray(response.time_s), "force_n": np.asarray(response.force_n),
        "load_cell_n": np.asarray(response.load_cell_n), "sensors": _sensor_json(response, span),
        "model_frequency_hz": np.asarray(solved_modes.frequency_hz)[np.asarray(solved_modes.valid)],
    }
    if out_of_plane is not None:
        out["model_out_of_plane_frequency_hz"] = np.asarray(out_of_plane.frequency_hz)[np.asarray(out_of_plane.valid)]
    files = {}
    if csv_path:
        files[csv_path] = _response_csv(response, len(rig.sensor_directions))
        out["csv"] = csv_path
    if plot_path:
        from .plot import response_png

        files[plot_path] = response_png(out, title)
        out["plot"] = plot_path
    write_atomically(files)
    if progress:
        progress(f"done in {wall:.1f} s")
    return json_ready(out)


def _family_json(diagram, found, model, matched, kind_names, band_hz):
    """The ``model``, ``identified``, ``stabilisation`` and ``combination_tones`` entries of one family's
    identification (`modal_test`'s in-plane one or a `FamilyTest`), and the model rows in the band."""
    from ..analyses.identify import combination_columns, combination_tone

    rows = []
    for i in range(model.frequency_hz.shape[0]):
        f, z = float(model.frequency_hz[i]), float(model.damping_ratio[i])
        if not (band_hz[0] <= f <= band_hz[1]) or not bool(model.valid[i]):
            continue
        j = int(matched[i])
        row = {"frequency_hz": f, "damping_ratio": z, "kind": kind_names[int(model.kind[i])],
               "identified_hz": None, "identified_damping_ratio": None, "frequency_error": None,
               "damping_error": None}
        if j >= 0:
            fi, zi = float(found.frequency_hz[j]), float(found.damping_ratio[j])
            row.update(identified_hz=fi, identified_damping_ratio=zi, frequency_error=fi / f - 1,
                       damping_error=zi / z - 1 if z > 0 else None)
        rows.append(row)
    if diagram is None:
        return {"identified": [], "model": rows, "stabilisation": None, "combination_tones": []}, rows, []
    poles = [[int(p), float(fi), float(zi), int(si)]
             for p, fs, zs, ss in zip(diagram.orders, diagram.frequency_hz, diagram.damping_ratio, diagram.status,
                                      strict=True)
             for fi, zi, si in zip(fs, zs, ss, strict=True)]
    frf = diagram.frf
    model_hz = [row["frequency_hz"] for row in rows]
    identified = []
    for f, z, support in zip(found.frequency_hz, found.damping_ratio, found.support, strict=True):
        nearest = int(np.argmin(np.abs(frf.frequency_hz - f)))
        shape = np.imag(frf.h[nearest])  # quadrature picking: the imaginary part of H1 at the pole
        shape = shape / shape[np.argmax(np.abs(shape))]
        identified.append({"frequency_hz": float(f), "damping_ratio": float(z), "support": int(support),
                           "shape_at_sensors": shape, "combination": combination_tone(float(f), model_hz)})
    tones = combination_columns(diagram, model_hz)
    return ({"identified": identified, "model": rows,
             "stabilisation": {"orders": np.asarray(diagram.orders), "poles": poles}, "combination_tones": tones},
            rows, tones)


def _channels_json(response, channels) -> list[dict]:
    positions, directions = np.asarray(response.positions_m), np.asarray(response.directions)
    return [{"position_m": float(positions[c]), "direction_name": direction_name(directions[c])} for c in channels]


def run_modaltest(experiment: Experiment, band_hz, plot_path=None, progress=None) -> dict:
    """Run `modal_test` of ``experiment`` in the band ``band_hz`` [Hz] and return the ``modaltest`` JSON
    object; write the optional figure (in 3-D one stabilisation diagram per family)."""
    from ..analyses.experiment import Identification, check_band, check_identifiable, modal_test, prepare_test
    from ..solvers.loads import Hammer
    from ..solvers.spatial_modes import SPATIAL_KIND_NAMES

    cable, tension_n, segments, excitation, description, rig, solver, chain, title = experiment
    if not isinstance(excitation, Hammer):
        raise ValueError("a modal test needs a hammer (--hammer-segment or --hammer-position), not --release-mass")
    linear = prepare_test(cable, tension_n, excitation, segments, rig, solver, chain).linear  # before progress
    duration_s, end_condition = rig.duration_s, rig.end_condition
    check_band(band_hz, rig.sample_rate_hz)
    check_identifiable(cable, excitation, rig)
    start = time.perf_counter()
    if progress:
        progress(f"hammer test of {duration_s:g} s at {tension_n:g} N, then LSCF (the first call compiles)")
    test = modal_test(cable, tension_n, excitation, segments, rig, solver, Identification(band_hz), chain)
    if not bool(test.response.ok):
        from ..solvers.modal import MODE_EQUILIBRIUM_FAILED

        converged = not bool(np.any(np.asarray(test.model.status) == MODE_EQUILIBRIUM_FAILED))
        raise ValueError(simulation_failure(tension_n, converged, description, rig, solver))
    in_plane, rows, tones = _family_json(test.diagram, test.identified, test.model, test.matched, KIND_NAMES, band_hz)
    frf = test.diagram.frf
    in_band = (frf.frequency_hz >= band_hz[0]) & (frf.frequency_hz <= band_hz[1])
    planar_channels = test.channels
    out = {
        "tension_n": float(tension_n), "segments": segments, "end_condition": end_condition,
        "method": "linear" if linear else "nonlinear", "chain_model": chain.name,
        "integrator": None if linear else integrator_name(solver),
        "excitation": description, "band_hz": list(band_hz), "window_decay_1_s": frf.window_decay_1_s,
        "wall_time_s": time.perf_counter() - start,
        "sensors_m": np.asarray(test.response.positions_m)[planar_channels],
        "channels": _channels_json(test.response, planar_channels),
        **in_plane,
        "frf": {"frequency_hz": frf.frequency_hz[in_band], "accelerance_real_m_s2_n": np.real(frf.h[in_band]),
                "accelerance_imag_m_s2_n": np.imag(frf.h[in_band]), "coherence": frf.coherence[in_band]},
        "out_of_plane": None,
    }
    families = []
    if test.out_of_plane is not None:
        family = test.out_of_plane
        entry, oop_rows, oop_tones = _family_json(family.diagram, family.identified, family.model, family.matched,
                                                  SPATIAL_KIND_NAMES, band_hz)
        out["out_of_plane"] = {"channels": _channels_json(test.response, family.channels), **entry}
        families.append(("out-of-plane family: ", family.diagram, family.identified, oop_rows, oop_tones))
    if plot_path:
        from .plot import stabilisation_png

        write_atomically({plot_path: stabilisation_png(test.diagram, test.identified, rows, tones, title, families)})
        out["plot"] = plot_path
    return json_ready(out)
