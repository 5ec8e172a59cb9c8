"""Monte Carlo studies (jaxcable.analyses.montecarlo, jaxcable.io.montecarlo_study): samples as a pure
function of (seed, index), inverse CDFs against scipy's, a tension distribution through the taut-string
(beam-string) formula, resuming an interrupted study, and a store of another study refused."""

import json

import numpy as np
import pytest
from scipy import stats

from jaxcable.analyses.montecarlo import Distribution, sample_parameters, summary_statistics
from jaxcable.analyses.theory import beam_string_frequencies_hz
from jaxcable.io.datasets import open_results
from jaxcable.io.kinds import load_sweep_study as load_study, run_study

DISTRIBUTIONS = (Distribution("tension_n", "normal", (350.0, 7.0)),
                 Distribution("axial_stiffness_n", "lognormal", (4.4e5, 0.1)),
                 Distribution("bending_stiffness_n_m2", "uniform", (0.44, 0.56)),
                 Distribution("mass_damping_1_s", "truncated_normal", (0.47, 0.2, 0.0, 1.5)))


@pytest.mark.parametrize("method", ["random", "sobol"])
def test_a_sample_depends_only_on_the_seed_and_its_index(method):
    whole = sample_parameters(DISTRIBUTIONS, 7, 0, 100, method)
    pieces = [sample_parameters(DISTRIBUTIONS, 7, a, b, method) for a, b in ((0, 37), (37, 64), (64, 100))]
    for name, values in whole.items():
        assert np.array_equal(values, np.concatenate([p[name] for p in pieces])), name  # bit for bit
    other = sample_parameters(DISTRIBUTIONS, 8, 0, 100, method)
    assert not np.array_equal(other["tension_n"], whole["tension_n"])


def test_inverse_cdfs_match_scipy():
    u = np.linspace(0.001, 0.999, 37)
    references = [stats.norm(350.0, 7.0), stats.lognorm(0.1, scale=4.4e5), stats.uniform(0.44, 0.12),
                  stats.truncnorm((0.0 - 0.47) / 0.2, (1.5 - 0.47) / 0.2, loc=0.47, scale=0.2)]
    for distribution, reference in zip(DISTRIBUTIONS, references, strict=True):
        np.testing.assert_allclose(distribution.inverse_cdf(u), reference.ppf(u), rtol=1e-10,
                                   err_msg=distribution.kind)


def _study(tmp_path, text, name="mc"):
    path = tmp_path / f"{name}.toml"
    path.write_text(text)
    return load_study(path)


TAUT = """study = "monte_carlo"
[cable]
gravity_m_s2 = 0.0
[monte_carlo]
samples = 48
seed = 3
segment_count = 40
modes = 2
chunk_size = 12
[parameters.tension_n]
distribution = "normal"
mean = 300.0
std = 30.0
"""


@pytest.mark.slow  # ~60 s of compiling on a 2-core machine
def test_a_tension_distribution_through_the_beam_string_formula(tmp_path):
    """Gravity off, only the tension uncertain: every sample's frequencies are the beam-string formula's
    at its tension (the model's discretisation error at n = 40: < 2e-4), so the summary's quantiles are the
    formula at the tension quantiles (a monotone map), its mean and std those of the samples' values,
    and the rank correlation with the tension is exactly 1.  Tolerance: the lumped model converges to the
    formula from above at order 2, 0.37 (k / n)^2 for mode k (measured at n = 40: 2.3e-4 and 9.2e-4);
    the test allows 0.5 (k / n)^2."""
    out = tmp_path / "out"
    out.mkdir()
    summary = run_study(_study(tmp_path, TAUT.replace("chunk_size = 12", "chunk_size = 12\ngradients = true")), out)
    data = open_results(out / "mc.zarr")
    tension, f = np.asarray(data["tension_n"]), np.asarray(data["frequency_hz"])
    assert np.all(np.asarray(data["ok"])) and dict(data.sizes) == {"sample": 48, "mode": 2, "chunk": 4, "parameter": 1}
    from jaxcable import Cable

    cable = Cable()
    theory = beam_string_frequencies_hz(tension, 3.6, float(cable.mass_per_length_kg_m),
                                        float(cable.bending_stiffness_n_m2), 2)
    tolerance = 0.5 * (np.arange(1, 3) / 40) ** 2
    assert np.all(np.abs(f / theory - 1) < tolerance) and np.all(f > theory)
    for j, mode in enumerate(summary["modes"]):
        assert mode["mean_hz"] == pytest.approx(f[:, j].mean(), rel=1e-14)
        assert mode["std_hz"] == pytest.approx(f[:, j].std(ddof=1), rel=1e-12)
        at_quantiles = beam_string_frequencies_hz(np.quantile(tension, [0.05, 0.5, 0.95]), 3.6,
                                                  float(cable.mass_per_length_kg_m),
                                                  float(cable.bending_stiffness_n_m2), 2)[:, j]
        np.testing.assert_allclose(mode["quantiles_hz"], at_quantiles, rtol=tolerance[j])
        assert mode["spearman"]["tension_n"] == pytest.approx(1.0, abs=1e-12)
        # one input: its first-order and total Sobol indices are 1.  The given-data estimator at 48 samples
        # in 7 bins counts the spread of f inside each bin as noise (the tail bins of a normal are wide):
        # 0.969 here, so 0.05; the Poincare bound is >= 1, and ~1 for a near-linear map
        assert mode["sobol_first_order"]["tension_n"] == pytest.approx(1.0, abs=0.05)
        assert mode["total_index_bound"]["tension_n"] == pytest.approx(1.0, abs=0.02)
    # per-sample gradients: d f / d T of the formula (central differences of it, step 1e-3 N: error ~1e-10),
    # within the same discretisation tolerance
    gradient = np.asarray(data["frequency_gradient"])
    assert gradient.shape == (48, 2, 1) and list(np.asarray(data["parameter"])) == ["tension_n"]
    slope = (beam_string_frequencies_hz(tension + 1e-3, 3.6, float(cable.mass_per_length_kg_m),
                                        float(cable.bending_stiffness_n_m2), 2)
             - beam_string_frequencies_hz(tension - 1e-3, 3.6, float(cable.mass_per_length_kg_m),
                                          float(cable.bending_stiffness_n_m2), 2)) / 2e-3
    assert np.all(np.abs(gradient[:, :, 0] / slope - 1) < tolerance)
    assert json.loads((out / "mc.json").read_text())["summary"]["ok"] == 48


@pytest.mark.slow  # the study's sample program (~40 s of compiling on a 2-core machine)
def test_an_interrupted_study_resumes_with_the_same_bits_and_another_study_is_refused(tmp_path):
    study = _study(tmp_path, TAUT)
    whole, resumed = tmp_path / "whole", tmp_path / "resumed"
    whole.mkdir()
    resumed.mkdir()
    run_study(study, whole)

    def stop_after_two_chunks(done, total):
        if done >= 24:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_study(study, resumed, progress=stop_after_two_chunks)
    done = np.asarray(open_results(resumed / "mc.zarr")["chunk_done"])
    assert done.tolist() == [True, True, False, False]
    summary = run_study(study, resumed)
    assert summary["computed_chunks"] == 2 and summary["chunks"] == 4
    a, b = open_results(whole / "mc.zarr"), open_results(resumed / "mc.zarr")
    for name in ("tension_n", "frequency_hz", "damping_ratio", "status", "ok"):
        assert np.array_equal(np.asarray(a[name]), np.asarray(b[name])), name
    changed = _study(tmp_path, TAUT.replace("seed = 3", "seed = 4"))
    with pytest.raises(ValueError, match=r"^out='.*mc.zarr' is invalid: the store holds another study"):
        run_study(changed, resumed)
    changed["overwrite"] = True
    assert run_study(changed, resumed)["computed_chunks"] == 4


def test_summary_statistics_of_known_values():
    x = np.arange(10.0)
    f = np.stack([2.0 * x + 1.0, -x**3], axis=1)
    ok = np.ones(10, dtype=bool)
    ok[3] = False
    s = summary_statistics({"x": x}, f, ok)
    kept = np.delete(np.arange(10.0), 3)
    assert s["ok"] == 9 and s["modes"][0]["mean_hz"] == pytest.approx(2.0 * kept.mean() + 1.0)
    assert s["modes"][0]["pearson"]["x"] == pytest.approx(1.0) and s["modes"][1]["spearman"]["x"] == pytest.approx(-1.0)


@pytest.mark.slow
def test_on_a_dask_cluster_with_a_worker_killed_mid_study_every_sample_is_there_once(tmp_path):
    """The chunks on a 2-worker Dask LocalCluster (``scheduler`` = its address); one worker process is
    killed (SIGKILL, by its pid) as soon as the first chunk is back.  Dask reruns what it held on the
    other worker; the store ends complete, each chunk flagged once, bit for bit the in-process result."""
    import os
    import signal

    from distributed import Client, LocalCluster

    study = _study(tmp_path, TAUT)
    here, there = tmp_path / "here", tmp_path / "there"
    here.mkdir()
    there.mkdir()
    run_study(study, here)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        # the pids through a client of our own, closed before the study opens its client: two clients of one
        # scheduler in one process share Dask's event loop, and a rescheduled gather then fails on it
        with Client(cluster) as client:
            pids = list(client.run(os.getpid).values())
        killed = []

        def kill_one(done, total):
            if done and not killed:
                os.kill(pids[0], signal.SIGKILL)
                killed.append(pids[0])

        study["scheduler"] = cluster.scheduler_address
        summary = run_study(study, there, progress=kill_one)
    assert killed and summary["computed_chunks"] == 4 and summary["ok"] == 48
    a, b = open_results(here / "mc.zarr"), open_results(there / "mc.zarr")
    assert np.asarray(b["chunk_done"]).all()
    for name in ("tension_n", "frequency_hz", "damping_ratio", "kind", "status", "ok"):
        assert np.array_equal(np.asarray(a[name]), np.asarray(b[name])), name


@pytest.mark.slow
def test_a_study_killed_after_some_chunks_resumes_to_the_same_bits(tmp_path):
    """``jaxcable sweep`` killed outright (SIGKILL: no clean-up runs) once its progress bar shows two of
    eight chunks done; the rerun computes only the chunks not flagged done, and the store ends bit for bit
    the uninterrupted run's at the same chunk size."""
    import os
    import signal
    import subprocess
    import sys

    path = tmp_path / "mc.toml"
    path.write_text(TAUT.replace("samples = 48", "samples = 96"))
    whole, killed = tmp_path / "whole", tmp_path / "killed"
    whole.mkdir()
    killed.mkdir()
    run_study(load_study(path), whole)
    proc = subprocess.Popen([sys.executable, "-m", "jaxcable.cli", "sweep", str(path), "--out", str(killed)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    frame = ""
    while True:  # the progress frames ("monte_carlo mc [###...] DONE/96 ..."), one per line off a terminal
        char = proc.stderr.read(1)
        assert char, f"the study ended before it was killed: {frame!r}"
        if char not in "\r\n":
            frame += char
            continue
        fields = frame.split("] ")
        if len(fields) > 1 and int(fields[1].split("/")[0]) >= 24:
            os.kill(proc.pid, signal.SIGKILL)
            break
        frame = ""
    proc.wait(timeout=60)
    assert proc.returncode == -signal.SIGKILL
    done = np.asarray(open_results(killed / "mc.zarr")["chunk_done"])
    assert 2 <= done.sum() < 8, done
    summary = run_study(load_study(path), killed)
    assert summary["computed_chunks"] == 8 - done.sum() and summary["ok"] == 96
    a, b = open_results(whole / "mc.zarr"), open_results(killed / "mc.zarr")
    for name in ("tension_n", "frequency_hz", "damping_ratio", "kind", "status", "ok", "chunk_done"):
        assert np.array_equal(np.asarray(a[name]), np.asarray(b[name])), name
