"""Hammer responses: jaxcable (nonlinear generalised-alpha and exponential, and linearised modal) against scipy's stiff
solvers on a numpy version of the same equations, each against a tight-tolerance reference; and 64
tensions in one batched call against 64 sequential calls.

Case: n = 30, 350 N, the calibrated damping of issue 4 (bending 2.8e-3 N m^2 s, mass 0.47 1/s), a 1 N,
3 ms half-sine hammer at segment 7, 2 s sampled at 1 kHz at midspan and 0.3 m from the right end.

Reference: diffrax Tsit5 (explicit, a different family from generalised-alpha) with rtol 1e-11, atol
1e-13, saved at 8 kHz (about 3.3 million steps, ~4.5 min; ``--reference FILE`` caches it).  Errors are
relative RMS errors over the 2 s at midspan: displacement and velocity against the reference samples;
acceleration against the reference after an 8th-order zero-phase Butterworth low-pass at 400 Hz applied
before decimation to 1 kHz (an anti-aliasing filter: the point-sampled acceleration of the lumped chain
carries ~8 % RMS of a 7 kHz shear mode that aliases into the band; see RESULTS.md).

scipy: solve_ivp Radau and LSODA on a hand-written numpy vector field (springs, dampers, gravity, the
hammer), given its constant Jacobian at rest (finite differences, once), integrated over the pulse and
the free decay separately so neither method steps across the pulse's kink.  BLAS threads are pinned to
1 (set below, before numpy loads): multi-threaded OpenBLAS is pathologically slow on this 2-core machine.

"Equal accuracy": for each jaxcable setting, the fastest scipy run whose displacement and velocity errors
are both no larger than that setting's larger one.

Run: .venv/bin/python benchmarks/dynamics_bench.py [--reference /tmp/ref.npz] [--quick]
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "OMP_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import platform  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

import diffrax  # noqa: E402
import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
import scipy.integrate  # noqa: E402
import scipy.signal  # noqa: E402

import jaxcable as jc  # noqa: E402
from jaxcable.physics.cable import segment_constants  # noqa: E402
from jaxcable.solvers.dynamics import Motion, _read_sensors, vector_field  # noqa: E402
from jaxcable.solvers.loads import initial_state  # noqa: E402

sys.path.insert(0, os.path.dirname(__file__))
from sweep_bench import NumpyChain  # noqa: E402

N, TENSION, FS, DURATION = 30, 350.0, 1000.0, 2.0
CABLE = jc.Cable(bending_damping_n_m2_s=2.8e-3, mass_damping_1_s=0.47)
SENSORS = jc.paper_sensors_m(CABLE)


class NumpyDynamics(NumpyChain):
    """The chain's equations of motion in numpy: springs and gravity from `NumpyChain`, dampers and
    mass damping and a hammer at a segment centre written out by hand."""

    def __init__(self, cable, n, stretch, hammer_index, peak, tau):
        super().__init__(cable, n)
        seg = segment_constants(cable, n)
        self.ca, self.cs = float(seg.axial_damping_n_s_m), float(seg.shear_damping_n_s_m)
        self.cb, self.alpha = float(seg.bending_damping_n_m_s), float(cable.mass_damping_1_s)
        self.stretch, self.hammer_index, self.peak, self.tau = stretch, hammer_index, peak, tau

    def damping(self, q, v):
        axial, shear, _, c, s = self._joints(q, self.stretch)
        th, th_dot = q[:, 2], v[:, 2]
        arm = 0.5 * self.l * np.stack([-np.sin(th), np.cos(th)], axis=1) * th_dot[:, None]
        a_dot, b_dot = v[:, :2] + arm, v[:, :2] - arm
        d_dot = np.vstack([b_dot, [0.0, 0.0]]) - np.vstack([[0.0, 0.0], a_dot])
        frame_dot = np.concatenate([th_dot, th_dot[-1:]])
        axial_rate = c * d_dot[:, 0] + s * d_dot[:, 1] + frame_dot * shear
        shear_rate = -s * d_dot[:, 0] + c * d_dot[:, 1] - frame_dot * axial
        bend_rate = np.concatenate([[0.0], th_dot[1:] - th_dot[:-1], [0.0]])
        ga, gs = self.w * self.ca * axial_rate, self.w * self.cs * shear_rate
        force = self.generalised(q, ga, gs, ga * shear - gs * axial, self.wb * self.cb * bend_rate, c, s)
        force[:, :2] += self.alpha * self.m * v[:, :2]
        return force

    def rhs(self, t, y):
        q, v = y[: 3 * self.n].reshape(self.n, 3), y[3 * self.n :].reshape(self.n, 3)
        force = -self.forces(q, self.stretch)[0] - self.damping(q, v)
        if t <= self.tau:
            force[self.hammer_index, 1] += self.peak * np.sin(np.pi * t / self.tau)
        return np.concatenate([v.reshape(-1), (force.reshape(-1) / self.mass)])


def rms(a, b):
    return float(np.sqrt(np.mean((np.asarray(a) - np.asarray(b)) ** 2) / np.mean(np.asarray(b) ** 2)))


def timed(fn, reps):
    jax.block_until_ready(fn())  # compile / warm up
    times = []
    for _ in range(reps):
        start = time.perf_counter()
        jax.block_until_ready(fn())
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def reference(path):
    if path and os.path.exists(path):
        return dict(np.load(path))
    disc = jc.discretise(N)
    eq = jc.solve_equilibrium(CABLE, TENSION, N)
    ham = jc.hammer(CABLE, N, segment=7, peak_n=1.0)
    motion = Motion(CABLE, disc, eq.stretch_m, ham)
    ts = jnp.arange(int(DURATION * 8 * FS) + 1) / (8 * FS)
    start = time.perf_counter()
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(vector_field), diffrax.Tsit5(), 0.0, DURATION, 1e-6, initial_state(eq), args=motion,
        saveat=diffrax.SaveAt(ts=ts),
        stepsize_controller=diffrax.PIDController(rtol=1e-11, atol=1e-13, jump_ts=jnp.array([0.003])),
        max_steps=2 * 10**7,
    )
    rates = jax.vmap(lambda t, q, v: vector_field(t, (q, v), motion))(ts, *sol.ys)
    r = _read_sensors(ts, sol.ys, rates, motion, eq, jnp.asarray(SENSORS))
    sos = scipy.signal.butter(8, 400.0, fs=8 * FS, output="sos")
    out = {"d": np.asarray(r.displacement_m)[::8], "v": np.asarray(r.velocity_m_s)[::8],
           "a": scipy.signal.sosfiltfilt(sos, np.asarray(r.acceleration_m_s2), axis=0)[::8],
           "a_raw": np.asarray(r.acceleration_m_s2)[::8], "l": np.asarray(r.load_cell_n)[::8],
           "seconds": time.perf_counter() - start, "steps": int(sol.stats["num_steps"])}
    if path:
        np.savez(path, **out)
    return out


def errors(resp, ref):
    return (rms(resp.displacement_m[:, 0], ref["d"][:, 0]), rms(resp.velocity_m_s[:, 0], ref["v"][:, 0]),
            rms(resp.acceleration_m_s2[:, 0], ref["a"][:, 0]))


def scipy_run(method, rtol, ref):
    eq = jc.solve_equilibrium(CABLE, TENSION, N)
    q0 = np.asarray(eq.coordinates)
    model = NumpyDynamics(CABLE, N, float(eq.stretch_m), 6, 1.0, 0.003)
    y0 = np.concatenate([q0.reshape(-1), np.zeros(3 * N)])
    h = 1e-7
    jac = np.stack([(model.rhs(1.0, y0 + h * e) - model.rhs(1.0, y0 - h * e)) / (2 * h) for e in np.eye(6 * N)], 1)
    ts = np.arange(int(DURATION * FS) + 1) / FS
    atol = np.concatenate([np.full(3 * N, 1e-9), np.full(3 * N, 1e-7)])
    start = time.perf_counter()
    first = scipy.integrate.solve_ivp(model.rhs, (0.0, 0.003), y0, method=method, rtol=rtol, atol=atol,
                                      jac=lambda t, y: jac, t_eval=ts[ts <= 0.003])
    second = scipy.integrate.solve_ivp(model.rhs, (0.003, DURATION), first.y[:, -1], method=method, rtol=rtol,
                                       atol=atol, jac=lambda t, y: jac, t_eval=ts[ts > 0.003])
    seconds = time.perf_counter() - start
    ys = np.concatenate([first.y, second.y], axis=1).T
    states = (jnp.asarray(ys[:, : 3 * N].reshape(-1, N, 3)), jnp.asarray(ys[:, 3 * N :].reshape(-1, N, 3)))
    motion = Motion(CABLE, jc.discretise(N), eq.stretch_m)
    rates = (states[1], states[1])  # acceleration not compared for scipy
    r = _read_sensors(jnp.asarray(ts), states, rates, motion, eq, jnp.asarray(SENSORS))
    probe = y0 + 1e-6 * np.random.default_rng(0).standard_normal(y0.size)  # a state off equilibrium, mid-pulse
    state = (jnp.asarray(probe[: 3 * N]).reshape(N, 3), jnp.asarray(probe[3 * N :]).reshape(N, 3))
    theirs = vector_field(0.0005, state, Motion(CABLE, jc.discretise(N), eq.stretch_m,
                                                jc.hammer(CABLE, N, segment=7, peak_n=1.0)))
    ours = np.concatenate([np.asarray(x).reshape(-1) for x in theirs])
    agreement = np.max(np.abs(model.rhs(0.0005, probe) - ours)) / np.max(np.abs(ours))
    return seconds, first.nfev + second.nfev, (rms(r.displacement_m[:, 0], ref["d"][:, 0]),
                                               rms(r.velocity_m_s[:, 0], ref["v"][:, 0])), agreement


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reference", help="cache file for the reference solution (.npz)")
    parser.add_argument("--quick", action="store_true", help="skip scipy LSODA and the slowest settings")
    args = parser.parse_args()
    print(f"machine: {platform.machine()} {platform.processor() or ''}, {os.cpu_count()} cores, "
          f"jax {jax.__version__} ({jax.devices()[0].platform}), BLAS threads pinned to 1")
    ref = reference(args.reference)
    print(f"reference: Tsit5 rtol 1e-11, {int(ref['steps'])} steps, {float(ref['seconds']):.0f} s; "
          f"raw point-sampled vs anti-aliased acceleration differ by {rms(ref['a_raw'][:, 0], ref['a'][:, 0]):.3f} RMS")
    ham = jc.hammer(CABLE, N, segment=7, peak_n=1.0)
    rows = []
    print(f"\n{'method':<38} {'wall [s]':>9} {'disp err':>9} {'vel err':>9} {'acc err':>9} {'raw acc':>9}")
    cases = [("generalised-alpha", 2), ("generalised-alpha", 4), ("generalised-alpha", 8), ("exponential", 1),
             ("exponential", 2)]
    for integrator, substeps in cases:
        def run(i=integrator, s=substeps):
            return jc.time_response(CABLE, TENSION, ham, N, solver=jc.INTEGRATORS[i](substeps=s))

        resp = run()
        t = timed(run, 5)
        e = errors(resp, ref)
        raw = rms(resp.acceleration_m_s2[:, 0], ref["a_raw"][:, 0])
        rows.append((f"jaxcable {integrator}, {substeps} substeps", t, e))
        print(f"{rows[-1][0]:<38} {t:>9.3f} {e[0]:>9.2e} {e[1]:>9.2e} {e[2]:>9.2e} {raw:>9.2e}", flush=True)
    resp = jc.time_response(CABLE, TENSION, ham, N, solver=jc.LinearResponse())
    t_lin = timed(lambda: jc.time_response(CABLE, TENSION, ham, N, solver=jc.LinearResponse()), 10)
    e = errors(resp, ref)
    print(f"{'jaxcable linearised (modal)':<38} {t_lin:>9.3f} {e[0]:>9.2e} {e[1]:>9.2e} {e[2]:>9.2e}"
          "   (differs by the 1 N hit's nonlinearity)", flush=True)
    scipy_rows = []
    # LSODA needs ~370,000 right-hand sides at rtol 1e-4 (70 s here): it is run at its loosest setting only
    settings = [("Radau", 1e-2), ("Radau", 5e-3), ("Radau", 2e-3), ("Radau", 1e-3), ("Radau", 1e-4), ("Radau", 1e-6),
                ("LSODA", 1e-3)]
    for method, rtol in settings[:4] if args.quick else settings:
        seconds, nfev, (ed, ev), agreement = scipy_run(method, rtol, ref)
        scipy_rows.append((f"{method} rtol {rtol:g}", seconds, max(ed, ev)))
        print(f"{'scipy ' + method + f' rtol {rtol:g}':<38} {seconds:>9.3f} {ed:>9.2e} {ev:>9.2e} {'':>9} {'':>9}"
              f"   ({nfev} rhs calls)", flush=True)
    print(f"numpy vector field agrees with jaxcable's to {agreement:.1e} (max relative)")
    default = rows[1]
    print(f"\nnonlinear 2 s response, generalised-alpha 4 substeps: {default[1]:.3f} s at {max(default[2][:2]):.2e} "
          f"RMS error (target <= 0.3 s at <= 1 %); linearised: {1e3 * t_lin:.1f} ms (target <= 20 ms)")
    for name, seconds, err in rows:  # equal accuracy: the fastest scipy run at least as accurate (disp and vel)
        matches = [r for r in scipy_rows if r[2] <= max(err[:2])]
        if matches:
            best = min(matches, key=lambda r: r[1])
            print(f"{name} ({max(err[:2]):.1e}): best scipy as accurate is {best[0]} ({best[2]:.1e}), {best[1]:.2f} s "
                  f"-> {best[1] / seconds:.1f}x faster (target >= 10x)")
    tensions = np.linspace(150.0, 450.0, 64)
    for label, linear, integrator, substeps, batch_size in (
        ("generalised-alpha", False, "generalised-alpha", 4, None),
        ("generalised-alpha, batch_size 8", False, "generalised-alpha", 4, 8),
        ("exponential", False, "exponential", 1, None),
        ("exponential, batch_size 1", False, "exponential", 1, 1),
        ("linearised", True, "generalised-alpha", 4, None),
    ):
        options = dict(solver=jc.LinearResponse() if linear else jc.INTEGRATORS[integrator](substeps=substeps))
        t_batch = timed(lambda o=options, b=batch_size: jc.response_sweep(CABLE, tensions, ham, N, **o,
                                                                         batching=jc.Batching(batch_size=b)), 2)

        def loop(o=options):
            return [jc.time_response(CABLE, float(t), ham, N, **o) for t in tensions]

        t_loop = timed(loop, 1)
        print(f"64 tensions, {label}: batched {t_batch:.3f} s, sequential {t_loop:.3f} s -> "
              f"{t_loop / t_batch:.2f}x (target >= 3x)", flush=True)


if __name__ == "__main__":
    main()
