"""Tension sweeps and mixed-n batches: jaxcable.analyses.sweeps.sweep against a Python loop and a numpy/scipy baseline.

Side by side, in one run:
1. ``sweep``: 1,000 tensions (50-500 N) at n = 30, gravity on, 6 modes, one compiled batched program;
2. the same 1,000 through a Python loop of `solve_modes` calls (jitted single configurations);
3. a plain numpy/scipy implementation of the same model, what a user would otherwise write: hand-coded
   forces of the same springs, ``scipy.optimize.root`` (hybr, finite-difference Jacobian) for the
   equilibrium at the target load-cell tension from the same catenary start, a finite-difference
   Hessian and ``scipy.linalg.eigh``.  It is timed on a subset and scaled to 1,000; its frequencies are
   checked against jaxcable's (same model) and the agreement printed;
4. the mixed-n convergence batch (n = 5 ... 160, 6 counts) as one padded program against per-n
   compiled programs (steady state, compile excluded).

BLAS threads are pinned to 1 (OPENBLAS_NUM_THREADS etc., set below before numpy loads): multi-threaded
OpenBLAS is pathologically slow on small matrices on a 2-core machine.

Run: .venv/bin/python benchmarks/sweep_bench.py [--configs 1000] [--baseline-configs 20]
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "OMP_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import platform  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402

import jax  # noqa: E402
import numpy as np  # noqa: E402
import scipy.linalg  # noqa: E402
import scipy.optimize  # noqa: E402

import jaxcable as jc  # noqa: E402
from jaxcable.analyses.sweeps import sweep  # noqa: E402
from jaxcable.physics.cable import segment_constants  # noqa: E402
from jaxcable.solvers.statics import _horizontal_from_tension, catenary_guess  # noqa: E402


class NumpyChain:
    """The jaxcable model (pinned ends) in plain numpy: forces by hand, Jacobian/Hessian by differences."""

    def __init__(self, cable: jc.Cable, n: int):
        seg = segment_constants(cable, n)
        self.n, self.span = n, float(cable.span_m)
        self.l, self.m = float(seg.length_m), float(seg.mass_kg)
        self.ka, self.ks, self.kb = float(seg.axial_n_m), float(seg.shear_n_m), float(seg.bending_n_m)
        self.g = float(cable.gravity_m_s2)
        self.w = np.ones(n + 1)
        self.w[[0, -1]] = 2.0  # wall joints: half segments, double stiffness
        self.wb = np.ones(n + 1)
        self.wb[[0, -1]] = 0.0  # pinned: no wall torsion
        self.mass = np.tile([self.m, self.m, float(seg.inertia_kg_m2)], n)

    def _joints(self, q, stretch):
        th = q[:, 2]
        half = 0.5 * self.l * np.stack([np.cos(th), np.sin(th)], axis=1)
        a, b = q[:, :2] + half, q[:, :2] - half
        left = np.vstack([[0.0, 0.0], a])
        right = np.vstack([b, [self.span + stretch, 0.0]])
        frame = np.concatenate([th, th[-1:]])  # segment to the right; the last joint: the held segment
        d = right - left
        c, s = np.cos(frame), np.sin(frame)
        axial, shear = c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]
        bend = np.concatenate([[0.0], th[1:] - th[:-1], [0.0]])
        return axial, shear, bend, c, s

    def forces(self, q, stretch):
        """Gradient of the potential energy, ``(n, 3)``, and the load-cell reading [N]."""
        axial, shear, bend, c, s = self._joints(q, stretch)
        fa, fs = self.w * self.ka * axial, self.w * self.ks * shear
        grad = self.generalised(q, fa, fs, fa * shear - fs * axial, self.wb * self.kb * bend, c, s)
        grad[:, 1] += self.m * self.g
        return grad, 2.0 * self.ka * axial[0]

    def generalised(self, q, fa, fs, torque_frame, moment, c, s):
        """Generalised forces ``(n, 3)`` of joint forces fa (axial), fs (shear) in the joint frames, the
        frame torques and the bending moments (the transpose of the joint kinematics)."""
        force_right = np.stack([fa * c - fs * s, fa * s + fs * c], axis=1)  # on the right point
        grad = np.zeros((self.n, 3))
        th = q[:, 2]
        dpoint = 0.5 * self.l * np.stack([-np.sin(th), np.cos(th)], axis=1)  # dA/dtheta = -dB/dtheta
        # right point of joint j is B_j (j < n); left point of joint j is A_{j-1} (j > 0)
        grad[:, :2] += force_right[:-1]
        grad[:, 2] -= np.sum(force_right[:-1] * dpoint, axis=1)
        grad[:, :2] -= force_right[1:]
        grad[:, 2] -= np.sum(force_right[1:] * dpoint, axis=1)
        grad[:, 2] += torque_frame[:-1]
        grad[-1, 2] += torque_frame[-1]
        grad[:, 2] += moment[:-1] - moment[1:]
        return grad

    def modes(self, cable, tension_n, count=6):
        q0, chord = catenary_guess(cable, _horizontal_from_tension(cable, tension_n), jc.discretise(self.n))
        z0 = np.concatenate([np.asarray(q0).reshape(-1), [float(chord) - self.span]])
        ea = float(cable.axial_stiffness_n)

        def residual(z):
            grad, reading = self.forces(z[:-1].reshape(self.n, 3), z[-1])
            return np.concatenate([grad.reshape(-1) / ea, [reading / tension_n - 1.0]])

        sol = scipy.optimize.root(residual, z0, method="hybr", options={"xtol": 1e-13})
        q, stretch = sol.x[:-1].reshape(self.n, 3), sol.x[-1]
        h = 1e-7 * np.maximum(np.abs(q.reshape(-1)), 1e-2)
        stiffness = np.empty((3 * self.n, 3 * self.n))
        for i in range(3 * self.n):  # central differences of the forces
            dq = np.zeros(3 * self.n)
            dq[i] = h[i]
            plus = self.forces((q.reshape(-1) + dq).reshape(self.n, 3), stretch)[0].reshape(-1)
            minus = self.forces((q.reshape(-1) - dq).reshape(self.n, 3), stretch)[0].reshape(-1)
            stiffness[:, i] = (plus - minus) / (2 * h[i])
        stiffness = 0.5 * (stiffness + stiffness.T)
        omega2 = scipy.linalg.eigh(stiffness, np.diag(self.mass), eigvals_only=True)
        return np.sqrt(np.abs(omega2[:count])) / (2 * np.pi), sol.success


def _median_time(fn, reps):
    times = []
    for _ in range(reps):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--configs", type=int, default=1000)
    parser.add_argument("--baseline-configs", type=int, default=20)
    parser.add_argument("--loop-configs", type=int, default=1000)
    args = parser.parse_args()
    print(f"# {platform.processor() or platform.machine()}, {os.cpu_count()} cores, {jax.devices()[0].platform}, "
          f"jax {jax.__version__}, OPENBLAS_NUM_THREADS={os.environ['OPENBLAS_NUM_THREADS']}")
    cable, n, count = jc.Cable(), 30, 6
    tension = np.linspace(50.0, 500.0, args.configs)

    t = time.perf_counter()
    result = sweep(cable, tension, n, count)
    jax.block_until_ready(result.modes.frequency_hz)
    first = time.perf_counter() - t
    batched = _median_time(lambda: jax.block_until_ready(sweep(cable, tension, n, count).modes.frequency_hz), 3)
    print(f"sweep, {args.configs} tensions, n={n}: first call {first:.2f} s (compile {first - batched:.2f} s), "
          f"steady {batched:.3f} s ({1e3 * batched / args.configs:.3f} ms/config), "
          f"failed {int((~np.asarray(result.ok)).sum())}")

    jc.solve_modes(cable, float(tension[0]), n, count)  # compile
    loop_t = tension[: args.loop_configs]
    t = time.perf_counter()
    for tb in loop_t:
        jax.block_until_ready(jc.solve_modes(cable, float(tb), n, count).modes.frequency_hz)
    loop = (time.perf_counter() - t) * args.configs / loop_t.size
    print(f"python loop of solve_modes: {loop:.2f} s per {args.configs} ({1e3 * loop / args.configs:.2f} ms/config)")

    chain = NumpyChain(cable, n)
    pick = np.linspace(0, args.configs - 1, args.baseline_configs).astype(int)
    t = time.perf_counter()
    base_f = [chain.modes(cable, float(tension[i]), count) for i in pick]
    base = (time.perf_counter() - t) * args.configs / pick.size
    agree = max(np.max(np.abs(f / np.asarray(result.modes.undamped_frequency_hz[i]) - 1))
                for (f, _), i in zip(base_f, pick, strict=True))
    print(f"numpy/scipy baseline: {base:.1f} s per {args.configs} ({1e3 * base / args.configs:.1f} ms/config, "
          f"timed on {pick.size}), all converged: {all(ok for _, ok in base_f)}, "
          f"max |f_scipy / f_jaxcable - 1| = {agree:.1e}")
    print(f"ratios: loop / sweep = {loop / batched:.1f}x, scipy / sweep = {base / batched:.0f}x "
          f"(targets: sweep <= 2 s, >= 50x scipy)")

    counts = np.array([5, 10, 20, 40, 80, 160])
    free = jc.Cable(gravity_m_s2=0.0)
    jax.block_until_ready(sweep(free, 350.0, counts, 4).modes.frequency_hz)
    padded = _median_time(lambda: jax.block_until_ready(sweep(free, 350.0, counts, 4).modes.frequency_hz), 5)
    for c in counts:
        jc.solve_modes(free, 350.0, int(c), 4)
    per_n = _median_time(
        lambda: [jax.block_until_ready(jc.solve_modes(free, 350.0, int(c), 4).modes.frequency_hz) for c in counts], 5
    )
    print(f"mixed n {counts.tolist()}: padded one program {1e3 * padded:.1f} ms, per-n programs total "
          f"{1e3 * per_n:.1f} ms, padded / per-n = {padded / per_n:.2f} (target <= 2)")


if __name__ == "__main__":
    main()
