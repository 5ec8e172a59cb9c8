"""Calibration: mode matching, loss gradient against finite differences, synthetic recovery within the
reported standard errors, hold-out prediction, data files and the CLI."""

import json

import jax.numpy as jnp
import numpy as np
import pytest

from jaxcable import Cable
from jaxcable.analyses.calibrate import (
    _informed,
    _Problem,
    _residual_and_jacobian,
    _uncertainty,
    calibrate,
    match_modes,
    predict,
)
from jaxcable.analyses.measurements import ModalData, load_modal_data, table3

TRUE = {"axial_stiffness_n": 6e5, "tension_scale": 1.02, "mass_damping_1_s": 0.4, "bending_damping_n_m2_s": 2e-3}
FREE = tuple(TRUE)
N = 12


def test_matching_is_order_preserving_skips_missing_modes_and_ignores_invalid_ones():
    model = np.array([2.0, 4.1, 6.2, 8.0, 10.0])
    np.testing.assert_array_equal(match_modes(model, np.array([4.0, 8.1, 9.9])), [1, 3, 4])
    np.testing.assert_array_equal(match_modes(model, np.array([2.1, 6.0])), [0, 2])
    model[1] = np.nan
    np.testing.assert_array_equal(match_modes(model, np.array([2.1, 4.1, 6.0])), [0, 2, 3])


def synthetic(noise_f=0.0, noise_z=0.0, seed=1):
    cable = Cable(axial_stiffness_n=TRUE["axial_stiffness_n"], mass_damping_1_s=TRUE["mass_damping_1_s"],
                  bending_damping_n_m2_s=TRUE["bending_damping_n_m2_s"])
    tensions = np.repeat([120.0, 200.0, 300.0, 420.0], 3)
    base = ModalData([{"tension_n": t, "measured_hz": 1.0 + i % 3} for i, t in enumerate(tensions)], "synthetic")
    fit = predict(cable, base, N, TRUE["tension_scale"], 0.0)  # 1-3 Hz placeholders: matched to modes 1-3
    rng = np.random.default_rng(seed)
    records = [{"tension_n": t, "measured_hz": f * (1 + noise_f * rng.standard_normal()),
                "measured_damping_ratio": z * np.exp(noise_z * rng.standard_normal())}
               for t, f, z in zip(tensions, fit["model_hz"], fit["model_damping_ratio"], strict=True)]
    return ModalData(records, "synthetic")


def test_loss_gradient_matches_finite_differences():
    data = synthetic()
    tensions = np.unique(data.tension_n)
    rows = tuple(jnp.asarray(np.flatnonzero(data.tension_n == t)) for t in tensions)
    problem = _Problem(Cable(), FREE, jnp.asarray(tensions), rows, jnp.asarray(data.measured_hz) * 1.03,
                       jnp.asarray(data.measured_damping_ratio) * 1.5, jnp.ones(len(data)), jnp.asarray([1.0, 0.1]),
                       jnp.asarray(True), N, 5)
    assignment = tuple(jnp.arange(3) for _ in tensions)
    u = jnp.asarray([0.3, -0.2, 0.4, -0.5])
    r, jac, _ = _residual_and_jacobian(problem, u, assignment)
    grad = 2.0 * np.asarray(jac.T @ r)

    def loss(v):
        return float(jnp.sum(_residual_and_jacobian(problem, jnp.asarray(v), assignment)[0] ** 2))

    h = np.finfo(float).eps ** (1 / 3)
    fd = np.array([(loss(u + h * e) - loss(u - h * e)) / (2 * h) for e in np.eye(4)])
    # the loss carries ~1e-11 round-off (equilibrium and eigenvalue tolerances), i.e. ~1e-6 FD noise
    np.testing.assert_allclose(grad, fd, rtol=1e-5, atol=1e-6 * np.abs(fd).max())


@pytest.fixture(scope="module")
def recovered():
    return calibrate(Cable(), synthetic(noise_f=0.002, noise_z=0.05), FREE, segment_count=N, robust=False,
                     starts=2, weights=(1.0, 0.05))


def test_synthetic_parameters_are_recovered_within_their_standard_errors(recovered):
    truth = np.array([TRUE[name] for name in recovered.free])
    z_scores = np.abs(recovered.values - truth) / recovered.standard_errors
    assert np.all(z_scores < 3.0), dict(zip(recovered.free, z_scores, strict=True))
    assert np.all(recovered.standard_errors < 0.2 * truth)  # and the data do constrain them
    assert np.all(np.abs(np.diag(recovered.correlation) - 1.0) < 1e-9)
    assert recovered.warnings == ()


def test_noise_free_synthetic_data_are_fitted_exactly():
    cal = calibrate(Cable(), synthetic(), FREE, segment_count=N, robust=False, starts=1, weights=(1.0, 0.05))
    np.testing.assert_allclose(cal.values, [TRUE[n] for n in cal.free], rtol=2e-3)
    assert cal.loss < 1e-8


def test_holdout_is_predicted_not_fitted():
    data = synthetic(noise_f=0.002, noise_z=0.05)
    cal = calibrate(Cable(), data, FREE, holdout_tensions=[300.0], segment_count=N, robust=False, starts=1)
    held = cal.fit["holdout"]
    assert held.sum() == 3 and np.all(data.tension_n[held] == 300.0)
    err = np.abs(cal.fit["model_hz"] / data.measured_hz - 1)
    assert np.all(err[held] < 0.02)  # predicted from the other tensions
    with pytest.raises(ValueError, match="holdout=555"):
        calibrate(Cable(), data, FREE, holdout_tensions=[555.0], segment_count=N)


def test_table3_ships_with_the_paper_values():
    data = table3()
    assert len(data) == 18 and data.tensions_n.tolist() == [91.4, 140.6, 230.8, 300.7, 350.0, 400.0]
    assert np.isnan(data.paper_hz).sum() == 3 and data.measured_damping_ratio[1] == pytest.approx(0.164)


@pytest.mark.parametrize(
    "text, message",
    [
        ("tension_n,measured_hz,colour\n100,5,red\n", "colour='red' is invalid: unknown key"),
        ("tension_n,measured_hz\n100,abc\n", "measured_hz='abc' is invalid"),
        ("tension_n,measured_hz,measured_damping_ratio\n100,5,4.0\n", "measured_damping_ratio=4.0"),
        ('{"modes": [{"tension_n": 100}]}', "measured_hz=None is invalid"),
    ],
)
def test_bad_data_files_name_the_key(tmp_path, text, message):
    path = tmp_path / "data.csv"
    path.write_text(text)
    with pytest.raises(ValueError, match=message.replace("(", r"\(")):
        load_modal_data(path)


def test_calibrate_command_json(tmp_path, cli):
    data = synthetic(noise_f=0.002, noise_z=0.05)
    path = tmp_path / "modes.json"
    path.write_text(json.dumps({"modes": data.records()}))
    study = tmp_path / "study.toml"
    study.write_text(f'study = "calibration"\nsegment_count = {N}\nstarts = 1\n')
    code, stdout, err = cli("calibrate", study, "--data", path, "--free", "axial_stiffness_n", "tension_scale",
                            "mass_damping_1_s", "bending_damping_n_m2_s", "--holdout", "200", "--out",
                            tmp_path / "results", "--json")  # --out creates the folder
    assert code == 0, err[-2000:]
    out = json.loads(stdout)
    assert set(out["parameters"]) == set(FREE)
    assert all({"value", "standard_error"} <= set(p) for p in out["parameters"].values())
    assert len(out["modes"]) == 12 and sum(m["holdout"] for m in out["modes"]) == 3
    keys = {"tension_n", "measured_hz", "model_hz", "measured_damping_ratio", "model_damping_ratio", "holdout"}
    assert all(keys <= set(m) for m in out["modes"])
    assert sorted(p.name for p in (tmp_path / "results").iterdir()) == ["study.cable.toml", "study.csv", "study.json",
                                                                        "study.png"]
    # the calibrated cable as the start point: the fit starts at its solution and stays there
    code, again, err = cli("calibrate", study, "--data", path, "--free", "axial_stiffness_n", "tension_scale",
                           "mass_damping_1_s", "bending_damping_n_m2_s", "--holdout", "200", "--out",
                           tmp_path / "again", "--json", "--cable", tmp_path / "results" / "study.cable.toml")
    assert code == 0, err[-2000:]
    again = json.loads(again)
    assert again["loss"] <= out["loss"] * (1 + 1e-6) and again["iterations"] < out["iterations"]
    for name, p in again["parameters"].items():
        assert p["value"] == pytest.approx(out["parameters"][name]["value"], rel=1e-4), name
    code, _, err = cli("calibrate", "--free", "colour")
    assert code == 2 and err.count("\n") == 1 and "--free='colour'" in err


def test_parameters_the_data_cannot_inform_are_not_freed_or_get_no_standard_error():
    """Frequency-only data: no damping parameter is freed (a warning says which).  A residual that no
    parameter moves, or no residual degree of freedom, gives no standard error (NaN, null in JSON) instead
    of a tiny one."""
    data = synthetic()
    frequencies_only = ModalData([{"tension_n": t, "measured_hz": f} for t, f in
                                  zip(data.tension_n, data.measured_hz, strict=True)], "synthetic")
    held = np.zeros(len(data), dtype=bool)
    free, warnings = _informed(FREE, frequencies_only, held)
    assert free == ("axial_stiffness_n", "tension_scale")
    assert [w.split(" ")[0] for w in warnings] == ["mass_damping_1_s", "bending_damping_n_m2_s"]
    assert _informed(FREE, data, held) == (FREE, [])
    u = np.zeros(2)
    values = np.array([6e5, 1.02])
    rng = np.random.default_rng(0)
    jac = np.stack([rng.standard_normal(6), np.zeros(6)], axis=1)  # nothing depends on the second one
    errors, _, notes = _uncertainty(("axial_stiffness_n", "tension_scale"), u, values, rng.standard_normal(6), jac)
    assert np.isfinite(errors[0]) and np.isnan(errors[1])
    assert any("tension_scale is not identified" in n for n in notes)
    errors, _, notes = _uncertainty(("axial_stiffness_n", "tension_scale"), u, values, rng.standard_normal(1),
                                    rng.standard_normal((1, 2)))  # one residual, two parameters
    assert np.all(np.isnan(errors)) and any("no standard errors" in n for n in notes)
