"""The ``jaxcable`` command: argument parsing, tables, JSON output; errors become one line and exit 2.

JSON schema of ``jaxcable modes --json`` (one object on stdout)::

    {"segments": int, "gravity": bool, "end_condition": "pinned" | "clamped",
     "results": [{"tension_n": float, "stretch_m": float, "sag_m": float,
                  "horizontal_tension_n": float, "converged": bool,
                  "modes": [{"frequency_hz": float, "damped_frequency_hz": float,
                             "undamped_frequency_hz": float, "damping_ratio": float,
                             "kind": "symmetric" | "antisymmetric"}, ...]}, ...]}

``modes`` holds the ``--count`` lowest transverse cable modes in ascending frequency.

JSON of ``jaxcable sweep FILE --json``: ``{"study", "name", "files": {"csv", "json", "png"},
"wall_time_s", ...}`` plus the study's key numbers — tension sweep: ``configurations``, ``failed``,
``segment_count``, ``modes`` (tracked mode names), ``min_mac``, ``crossover_tension_n``,
``frequency_range_hz``; convergence: ``segment_counts``, ``extrapolated_hz``, ``observed_order``,
``accuracy``, ``required_segments``, ``failed``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys

__all__ = ["main", "build_parser"]


class CliError(Exception):
    """A user error: printed as one line, exit code 2."""


def _cable_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--segments", type=int, default=30, help="segment count n (default 30)")
    parser.add_argument("--no-gravity", action="store_true", help="switch gravity off")
    parser.add_argument("--ea", type=float, default=None, help="effective axial stiffness EA [N]")
    parser.add_argument("--ei", type=float, default=None, help="bending stiffness EI [N m^2]")
    parser.add_argument("--span", type=float, default=None, help="span [m] (default 3.6)")
    parser.add_argument("--axial-damping", type=float, default=0.0, help="axial damper modulus [N s]")
    parser.add_argument("--shear-damping", type=float, default=0.0, help="shear damper modulus [N s]")
    parser.add_argument(
        "--bending-damping", type=float, default=0.0, help="bending damper modulus [N m^2 s]"
    )
    parser.add_argument(
        "--mass-damping", type=float, default=0.0, help="mass-proportional damping alpha [1/s]"
    )
    parser.add_argument("--clamped", action="store_true", help="clamped instead of pinned ends")


def _cable_from(args):
    from .physics.cable import Cable

    fields = {
        "gravity_m_s2": 0.0 if args.no_gravity else 9.81,
        "axial_damping_n_s": args.axial_damping,
        "shear_damping_n_s": args.shear_damping,
        "bending_damping_n_m2_s": args.bending_damping,
        "mass_damping_1_s": args.mass_damping,
    }
    for name, value in (("axial_stiffness_n", args.ea), ("bending_stiffness_n_m2", args.ei),
                        ("span_m", args.span)):
        if value is not None:
            fields[name] = value
    for flag, value in (("--ea", args.ea), ("--ei", args.ei), ("--span", args.span)):
        if value is not None and not (math.isfinite(value) and value > 0):
            raise CliError(f"{flag}={value!r} is invalid: it must be a positive finite number")
    return Cable(**fields).validate()


def _end_condition(args) -> str:
    return "clamped" if args.clamped else "pinned"


def _float(value: float) -> float | None:
    value = float(value)
    return value if math.isfinite(value) else None


def _modes_command(args) -> dict:
    import numpy as np

    from .analyses.solve import solve_modes
    from .physics.model import discretise
    from .solvers.modal import KIND_NAMES, transverse_shapes

    tensions = args.tension or [350.0]
    cable = _cable_from(args)
    end = _end_condition(args)
    disc = discretise(args.segments, end_condition=end)
    out = {"segments": args.segments, "gravity": not args.no_gravity, "end_condition": end, "results": []}
    figures = []
    for tension in tensions:
        res = solve_modes(cable, tension, args.segments, args.count, end)
        eq, md = res.equilibrium, res.modes
        if not bool(eq.converged):
            raise CliError(f"tension={tension!r}: the equilibrium solver did not converge")
        kinds = [KIND_NAMES[int(k)] for k in np.asarray(md.kind)]
        out["results"].append(
            {
                "tension_n": float(tension),
                "stretch_m": float(eq.stretch_m),
                "sag_m": float(eq.sag_m),
                "horizontal_tension_n": float(eq.horizontal_tension_n),
                "converged": bool(eq.converged),
                "modes": [
                    {
                        "frequency_hz": _float(md.frequency_hz[i]),
                        "damped_frequency_hz": _float(md.damped_frequency_hz[i]),
                        "undamped_frequency_hz": _float(md.undamped_frequency_hz[i]),
                        "damping_ratio": _float(md.damping_ratio[i]),
                        "kind": kinds[i],
                    }
                    for i in range(args.count)
                    if bool(md.valid[i])
                ],
            }
        )
        if args.plot:
            x, shapes = transverse_shapes(md, eq, cable, disc)
            figures.append({"tension_n": float(tension), "x_m": np.asarray(x), "shapes": np.asarray(shapes),
                            "frequency_hz": np.asarray(md.frequency_hz), "kind": kinds})
    if args.plot:
        from .io.plot import plot_mode_shapes

        plot_mode_shapes(figures, args.plot)
        out["plot"] = args.plot
    return out


def _sweep_command(args) -> dict:
    from .analyses.sweeps import progress_bar
    from .io.study import load_study, run_study

    study = load_study(args.study)
    quiet = args.json or args.quiet
    out_dir = _make_folder(args.out or ".")
    progress = None if quiet else progress_bar(f"{study['study']} {study['name']}")
    return run_study(study, out_dir, progress=progress)


def _make_folder(out_dir: str) -> str:
    """``--out DIR``: create the folder (and its parents) before computing; a one-line error when that
    is impossible (a file of that name, no permission)."""
    try:
        os.makedirs(out_dir, exist_ok=True)
    except OSError as exc:
        raise CliError(f"--out={out_dir!r} is invalid: the folder cannot be created ({exc.strerror})") from None
    return out_dir


def _calibrate_command(args) -> dict:
    from .io.calibration_report import load_calibration_study, run_calibration

    study = load_calibration_study(args.study)
    if args.data:
        study["data"] = args.data
    if args.free:
        from .analyses.calibrate import check_free

        study["free"] = list(check_free(args.free, "--free"))
        study["start"] = {k: v for k, v in study["start"].items() if k in study["free"]}
    if args.holdout:
        study["holdout_n"] = list(args.holdout)
    if args.out:
        _make_folder(args.out)
    quiet = args.json or args.quiet
    progress = None if quiet else (lambda line: print(line, file=sys.stderr, flush=True))
    return run_calibration(study, args.out, progress=progress)


def _print_calibration(out: dict) -> None:
    print(f"calibration '{out['name']}' to {out['data']}: loss {out['loss']:.4e} after {out['iterations']} "
          f"iterations, {out['wall_time_s']:.1f} s")
    for name, p in out["parameters"].items():
        print(f"  {name:<24} {p['value']:>12.5g} +- {p['standard_error']:<10.3g} {p['unit']}")
    for line in out["warnings"]:
        print(f"  warning: {line}")
    print(f"  {'T [N]':>6} {'meas Hz':>8} {'model Hz':>8} {'err %':>6} {'meas zeta':>9} {'model zeta':>10}")
    for m in out["modes"]:
        model = m["model_hz"] if m["model_hz"] is not None else float("nan")
        zeta = m["model_damping_ratio"] if m["model_damping_ratio"] is not None else float("nan")
        measured_zeta = m["measured_damping_ratio"] if m["measured_damping_ratio"] is not None else float("nan")
        print(f"  {m['tension_n']:>6g} {m['measured_hz']:>8.3f} {model:>8.3f} "
              f"{100 * (model / m['measured_hz'] - 1):>6.2f} {measured_zeta:>9.4f} {zeta:>10.4f}"
              f"{'  hold-out' if m['holdout'] else ''}")
    for part, counts in out["agreement"].items():
        print(f"  {part}: {counts}")
    for kind, path in out.get("files", {}).items():
        print(f"  wrote {kind}: {path}")


def _experiment_options(args):
    from .io.experiment_report import excitation_from

    cable = _cable_from(args)
    if args.tension is None or not (math.isfinite(args.tension) and args.tension > 0):
        raise CliError(f"--tension={args.tension!r} is invalid: it must be a positive number of newtons")
    excitation, description = excitation_from(
        cable, args.segments, args.hammer_segment, args.hammer_position, args.peak, args.impulse,
        args.pulse_duration, args.release_mass, args.release_position)
    return cable, excitation, description


def _rig(args):
    from .physics.rig import Rig

    return Rig(args.duration, args.sample_rate, args.sensor, _end_condition(args))


def _progress(args):
    quiet = args.json or args.quiet
    return None if quiet else (lambda line: print(line, file=sys.stderr, flush=True))


def _simulate_command(args) -> dict:
    from .io.experiment_report import run_simulate

    if args.csv and not os.path.isdir(os.path.dirname(os.path.abspath(args.csv))):
        raise CliError(f"--csv={args.csv!r}: its folder does not exist")
    cable, excitation, description = _experiment_options(args)
    return run_simulate(cable, args.tension, args.segments, excitation, description, _rig(args), args.linear,
                        args.integrator, args.plot, args.csv, _progress(args))


def _modaltest_command(args) -> dict:
    from .io.experiment_report import run_modaltest

    cable, excitation, description = _experiment_options(args)
    return run_modaltest(cable, args.tension, args.segments, excitation, description, _rig(args), args.linear,
                         (args.band[0], args.band[1]), args.integrator, args.plot, _progress(args))


def _print_simulate(out: dict) -> None:
    print(f"{out['method']} {out['excitation']['kind']} response at T = {out['tension_n']:g} N, "
          f"{out['duration_s']:g} s at {out['sample_rate_hz']:g} Hz ({out['wall_time_s']:.1f} s)")
    for s in out["sensors"]:
        acc = [abs(v) for v in s["acceleration_m_s2"] if v is not None]
        disp = [abs(v) for v in s["displacement_m"] if v is not None]
        print(f"  sensor at {s['position_m']:.3f} m ({s['from_right_m']:.3f} m from right): "
              f"peak |a| = {max(acc):.4g} m/s^2, peak |w| = {max(disp) * 1e3:.4g} mm")
    cell = [v for v in out["load_cell_n"] if v is not None]
    print(f"  load cell: {min(cell):.4f} .. {max(cell):.4f} N")
    for key in ("csv", "plot"):
        if key in out:
            print(f"  wrote {key}: {out[key]}")


def _print_modaltest(out: dict) -> None:
    print(f"modal test at T = {out['tension_n']:g} N ({out['method']}), band {out['band_hz']} Hz, "
          f"{out['wall_time_s']:.1f} s")
    print(f"  {'model Hz':>9} {'model zeta':>10} {'ident Hz':>9} {'ident zeta':>10} {'df %':>7} {'dzeta %':>8}  kind")
    for m in out["model"]:
        if m["identified_hz"] is None:
            print(f"  {m['frequency_hz']:>9.4f} {m['damping_ratio']:>10.5f} {'-':>9} {'-':>10} {'':>7} {'':>8}  "
                  f"{m['kind']}")
            continue
        dz = m["damping_error"]
        print(f"  {m['frequency_hz']:>9.4f} {m['damping_ratio']:>10.5f} {m['identified_hz']:>9.4f} "
              f"{m['identified_damping_ratio']:>10.5f} {100 * m['frequency_error']:>7.3f} "
              f"{'' if dz is None else f'{100 * dz:.2f}':>8}  {m['kind']}")
    if "plot" in out:
        print(f"  wrote plot: {out['plot']}")


def _print_sweep(out: dict) -> None:
    print(f"{out['study']} '{out['name']}' done in {out['wall_time_s']:.1f} s")
    for key, value in out.items():
        if key not in ("study", "name", "wall_time_s", "files"):
            print(f"  {key}: {value}")
    for kind, path in out["files"].items():
        print(f"  wrote {kind}: {path}")


def _print_modes(out: dict) -> None:
    for res in out["results"]:
        print(
            f"T = {res['tension_n']:g} N   stretch = {res['stretch_m'] * 1e3:.4f} mm   "
            f"sag = {res['sag_m'] * 1e3:.3f} mm   H = {res['horizontal_tension_n']:.3f} N"
        )
        print(f"  {'mode':>4}  {'freq [Hz]':>10}  {'damping':>9}  kind")
        for i, mode in enumerate(res["modes"], 1):
            print(f"  {i:>4}  {mode['frequency_hz']:>10.4f}  {mode['damping_ratio']:>9.3e}  {mode['kind']}")
    if "plot" in out:
        print(f"figure written to {out['plot']}")


class _OneLineParser(argparse.ArgumentParser):
    """argparse, but a usage error is one line on stderr and exit code 2."""

    def error(self, message):
        print(f"jaxcable: error: {message} (see '{self.prog} --help')", file=sys.stderr)
        raise SystemExit(2)


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("jaxcable")
    except PackageNotFoundError:  # run from a source tree that was never installed
        return "unknown (not installed)"


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the `jaxcable` command (its sub-commands and every option)."""
    parser = _OneLineParser(prog="jaxcable", description="Lumped-segment cable dynamics in JAX.")
    parser.add_argument("--version", action="version", version=f"jaxcable {_version()}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_OneLineParser)
    p = sub.add_parser("modes", help="equilibrium and lowest transverse modes at given tensions")
    p.add_argument("--tension", type=float, action="append", help="load-cell tension [N]; repeatable")
    p.add_argument("--count", type=int, default=6, help="number of transverse modes (default 6)")
    _cable_arguments(p)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--plot", metavar="FILE.png", help="write a mode-shape figure")
    p.set_defaults(run=_modes_command, show=_print_modes)
    p = sub.add_parser("sweep", help="run a study file (tension sweep or convergence study)")
    p.add_argument("study", metavar="FILE.toml", help="study file, e.g. sweeps/tension_sweep.toml")
    p.add_argument("--out", metavar="DIR", help="folder for the CSV, JSON and PNG outputs (default .)")
    p.add_argument("--json", action="store_true", help="print one JSON object (files and key numbers)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(run=_sweep_command, show=_print_sweep)
    p = sub.add_parser("calibrate", help="fit model parameters to measured modal data (default: Table 3)")
    p.add_argument("study", metavar="STUDY.toml", nargs="?", help="calibration study file (optional)")
    p.add_argument("--data", metavar="FILE", help="measured modes, CSV or JSON (default: the paper's Table 3)")
    p.add_argument("--free", metavar="NAME", nargs="+", help="free parameters (see jaxcable.calibrate)")
    p.add_argument("--holdout", metavar="TENSION", type=float, nargs="+", help="tensions to predict, not fit")
    p.add_argument("--out", metavar="DIR", help="write NAME.json, NAME.csv, NAME.png into DIR")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--quiet", action="store_true", help="no per-iteration progress")
    p.set_defaults(run=_calibrate_command, show=_print_calibration)
    for name, helptext in (("simulate", "time response to a hammer hit or a released weight"),
                           ("modaltest", "virtual hammer modal test: FRFs, LSCF, stabilisation diagram")):
        p = sub.add_parser(name, help=helptext)
        p.add_argument("--tension", type=float, default=350.0, help="load-cell tension [N] (default 350)")
        _cable_arguments(p)
        p.add_argument("--hammer-segment", type=int, help="hammer at the centre of this segment, 1-based (default 7)")
        p.add_argument("--hammer-position", type=float, help="hammer at this arclength from the left support [m]")
        p.add_argument("--peak", type=float, help="hammer peak force [N] (default 1)")
        p.add_argument("--impulse", type=float, help="hammer impulse [N s] instead of --peak")
        p.add_argument("--pulse-duration", type=float, default=0.003, help="half-sine length [s] (default 0.003)")
        if name == "simulate":
            p.add_argument("--release-mass", type=float, help="experiment B: weight hung and released [kg]")
            p.add_argument("--release-position", type=float, help="where the weight hangs [m] (default midspan)")
        p.add_argument("--sensor", type=float, action="append",
                       help="sensor arclength from the left support [m]; repeatable (default: midspan and 0.3 m "
                            "from the right end)")
        p.add_argument("--duration", type=float, default=2.0 if name == "simulate" else 4.0,
                       help=f"record length [s] (default {2 if name == 'simulate' else 4})")
        p.add_argument("--sample-rate", type=float, default=1000.0, help="sampling rate [Hz] (default 1000)")
        p.add_argument("--linear", action="store_true", help="linearised (modal superposition) response")
        p.add_argument("--integrator", choices=("generalised-alpha", "exponential"), default="generalised-alpha",
                       help="nonlinear integrator: implicit generalised-alpha (default, any amplitude) or "
                            "exponential (faster and more accurate for small hammer hits)")
        p.add_argument("--json", action="store_true", help="print one JSON object")
        p.add_argument("--quiet", action="store_true", help="no progress lines")
        p.add_argument("--plot", metavar="FILE.png", help="write a figure")
        if name == "simulate":
            p.add_argument("--csv", metavar="FILE.csv", help="write the signals as CSV")
            p.set_defaults(run=_simulate_command, show=_print_simulate, release_mass=None)
        else:
            p.add_argument("--band", type=float, nargs=2, default=[1.0, 25.0], metavar=("LOW", "HIGH"),
                           help="identification band [Hz] (default 1 25)")
            p.set_defaults(run=_modaltest_command, show=_print_modaltest, release_mass=None, release_position=None)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse already printed a one-line usage error
        return 0 if exc.code == 0 else 2
    if getattr(args, "plot", None):
        folder = os.path.dirname(os.path.abspath(args.plot))
        if not os.path.isdir(folder):
            print(f"jaxcable: error: --plot={args.plot!r}: folder {folder!r} does not exist", file=sys.stderr)
            return 2
    import jax

    jax.config.update("jax_enable_x64", True)
    try:
        out = args.run(args)
    except (ValueError, CliError, TypeError) as exc:
        print(f"jaxcable: error: {exc}", file=sys.stderr)
        return 2
    try:
        if args.json:
            json.dump(out, sys.stdout)
            sys.stdout.write("\n")
        else:
            args.show(out)
        sys.stdout.flush()
    except BrokenPipeError:  # the reader closed the pipe (``| head``): stop quietly, as Unix tools do
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())  # so that the interpreter's last flush finds no broken pipe
        os.close(devnull)
        return 141
    return 0


if __name__ == "__main__":
    sys.exit(main())
