"""Calibration: mode matching, loss gradient against finite differences, synthetic recovery within the
reported standard errors, hold-out prediction, data files and the CLI."""

import json
import re

import jax.numpy as jnp
import numpy as np
import pytest

import jaxcable as jc
from jaxcable import Cable
from jaxcable.analyses.calibrate import (
    _informed,
    _Problem,
    _residual_and_jacobian,
    _uncertainty,
    calibrate,
    match_modes,
    match_pooled,
    predict,
)
from jaxcable.analyses.measurements import ModalData, load_modal_data, table3

TRUE = {"axial_stiffness_n": 6e5, "tension_scale": 1.02, "mass_damping_1_s": 0.4, "bending_damping_n_m2_s": 2e-3}
FREE = tuple(TRUE)
N = 12
#: The fits share one calibration program (~110 s of compiling on a 2-core machine): slow tier.
calibration_program = pytest.mark.slow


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


@pytest.mark.slow  # its own residual-and-Jacobian program (~50 s); the recovery tests check the fit itself
def test_loss_gradient_matches_finite_differences():
    data = synthetic()
    tensions = np.unique(data.tension_n)
    rows = tuple(jnp.asarray(np.flatnonzero(data.tension_n == t)) for t in tensions)
    problem = _Problem(Cable(), FREE, jnp.asarray(tensions), rows, jnp.asarray(data.measured_hz) * 1.03,
                       jnp.asarray(data.measured_damping_ratio) * 1.5, jnp.ones(len(data)), jnp.asarray([1.0, 0.1]),
                       jnp.asarray(True), jnp.asarray(0.0), N, 5)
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
    return calibrate(Cable(), synthetic(noise_f=0.002, noise_z=0.05), FREE, segment_count=N,
                     fit=jc.Fit(robust=False, starts=2, weights=(1.0, 0.05)))


@calibration_program
def test_synthetic_parameters_are_recovered_within_their_standard_errors(recovered):
    truth = np.array([TRUE[name] for name in recovered.free])
    z_scores = np.abs(recovered.values - truth) / recovered.standard_errors
    assert np.all(z_scores < 3.0), dict(zip(recovered.free, z_scores, strict=True))
    assert np.all(recovered.standard_errors < 0.2 * truth)  # and the data do constrain them
    assert np.all(np.abs(np.diag(recovered.correlation) - 1.0) < 1e-9)
    assert recovered.warnings == ()


@calibration_program
def test_noise_free_synthetic_data_are_fitted_exactly():
    cal = calibrate(Cable(), synthetic(), FREE, segment_count=N,
                    fit=jc.Fit(robust=False, starts=1, weights=(1.0, 0.05)))
    np.testing.assert_allclose(cal.values, [TRUE[n] for n in cal.free], rtol=2e-3)
    assert cal.loss < 1e-8


@calibration_program
def test_holdout_is_predicted_not_fitted():
    data = synthetic(noise_f=0.002, noise_z=0.05)
    cal = calibrate(Cable(), data, FREE, holdout=jc.Holdout([300.0]), segment_count=N,
                    fit=jc.Fit(robust=False, starts=1))
    held = cal.fit["holdout"]
    assert held.sum() == 3 and np.all(data.tension_n[held] == 300.0)
    err = np.abs(cal.fit["model_hz"] / data.measured_hz - 1)
    assert np.all(err[held] < 0.02)  # predicted from the other tensions
    with pytest.raises(ValueError, match="holdout=555"):
        calibrate(Cable(), data, FREE, holdout=jc.Holdout([555.0]), segment_count=N)


@calibration_program
def test_a_damping_holdout_fits_the_frequencies_and_only_predicts_the_damping():
    """The 300 N set's damping ratios corrupted 10x and held out of the damping residuals
    (``Holdout(damping_tensions=...)``): the fit equals the one on data where those damping ratios are blank (and
    the set's frequencies fitted), to 1e-6 in every parameter; the corrupted set pulls the damping
    parameters when it is fitted.  The fit flags the modes; a tension without modes is named."""
    data = synthetic(noise_f=0.002, noise_z=0.05)
    at = data.tension_n == 300.0
    records = data.records()
    corrupted = ModalData([{**r, "measured_damping_ratio": 10 * r["measured_damping_ratio"]} if a else r
                           for r, a in zip(records, at, strict=True)], "synthetic")
    blank = ModalData([{k: v for k, v in r.items() if k != "measured_damping_ratio"} if a else r
                       for r, a in zip(records, at, strict=True)], "synthetic")
    options = dict(segment_count=N, fit=jc.Fit(robust=False, starts=1))
    held = calibrate(Cable(), corrupted, FREE, holdout=jc.Holdout(damping_tensions=[300.0]), **options)
    reference = calibrate(Cable(), blank, FREE, **options)
    np.testing.assert_allclose(held.values, reference.values, rtol=1e-6)
    assert np.array_equal(held.fit["damping_holdout"], at) and not held.fit["holdout"].any()
    pulled = calibrate(Cable(), corrupted, FREE, **options)
    damping = [FREE.index("mass_damping_1_s"), FREE.index("bending_damping_n_m2_s")]
    truth = np.array([TRUE["mass_damping_1_s"], TRUE["bending_damping_n_m2_s"]])
    assert np.max(np.abs(held.values[damping] / truth - 1)) < 0.15
    assert np.max(np.abs(pulled.values[damping] / truth - 1)) > 0.3
    with pytest.raises(ValueError, match="damping_holdout=555"):
        calibrate(Cable(), data, FREE, holdout=jc.Holdout(damping_tensions=[555.0]), segment_count=N)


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


@calibration_program
def test_calibrate_command_json(tmp_path, cli):
    data = synthetic(noise_f=0.002, noise_z=0.05)
    path = tmp_path / "modes.json"
    path.write_text(json.dumps({"modes": data.records()}))
    study = tmp_path / "study.toml"
    study.write_text(f'study = "calibration"\nsegment_count = {N}\nstarts = 1\n')
    code, stdout, err = cli("calibrate", study, "--data", path, "--free", "axial_stiffness_n", "tension_scale",
                            "mass_damping_1_s", "bending_damping_n_m2_s", "--holdout", "200", "--damping-holdout",
                            "300", "--out", tmp_path / "results", "--json")  # --out creates the folder
    assert code == 0, err[-2000:]
    out = json.loads(stdout)
    assert set(out["parameters"]) == set(FREE)
    assert all({"value", "standard_error"} <= set(p) for p in out["parameters"].values())
    assert len(out["modes"]) == 12 and sum(m["holdout"] for m in out["modes"]) == 3
    assert [m["tension_n"] for m in out["modes"] if m["damping_holdout"]] == [300.0] * 3
    assert out["agreement"]["damping_holdout"]["modes"] == 3
    keys = {"tension_n", "measured_hz", "model_hz", "measured_damping_ratio", "model_damping_ratio", "holdout"}
    assert all(keys <= set(m) for m in out["modes"])
    assert sorted(p.name for p in (tmp_path / "results").iterdir()) == ["study.cable.toml", "study.csv", "study.json",
                                                                        "study.png"]
    # the calibrated cable as the start point: the fit starts at its solution and stays there
    code, again, err = cli("calibrate", study, "--data", path, "--free", "axial_stiffness_n", "tension_scale",
                           "mass_damping_1_s", "bending_damping_n_m2_s", "--holdout", "200", "--damping-holdout",
                           "300", "--out", tmp_path / "again", "--json", "--cable",
                           tmp_path / "results" / "study.cable.toml")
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
    free, warnings = _informed(FREE, frequencies_only.measured_damping_ratio)
    assert free == ("axial_stiffness_n", "tension_scale")
    assert [w.split(" ")[0] for w in warnings] == ["mass_damping_1_s", "bending_damping_n_m2_s"]
    assert _informed(FREE, data.measured_damping_ratio) == (FREE, [])
    u = np.zeros(2)
    values = np.array([6e5, 1.02])
    rng = np.random.default_rng(0)
    jac = np.stack([rng.standard_normal(6), np.zeros(6)], axis=1)  # nothing depends on the second one
    errors, _, notes, _ = _uncertainty(("axial_stiffness_n", "tension_scale"), u, values, rng.standard_normal(6), jac)
    assert np.isfinite(errors[0]) and np.isnan(errors[1])
    assert any("tension_scale is not identified" in n for n in notes)
    errors, _, notes, _ = _uncertainty(("axial_stiffness_n", "tension_scale"), u, values, rng.standard_normal(1),
                                    rng.standard_normal((1, 2)))  # one residual, two parameters
    assert np.all(np.isnan(errors)) and any("no standard errors" in n for n in notes)


def test_pooled_matching_is_the_minimum_cost_assignment_across_families():
    """Two families' modes pooled in any order: the assignment equals the brute-force minimum of the summed
    squared log-frequency distances over every injective assignment."""
    import itertools

    rng = np.random.default_rng(3)
    for _ in range(40):
        model = rng.uniform(1.0, 20.0, size=7)  # e.g. 4 in-plane then 3 out-of-plane, each family sorted
        model[:4].sort()
        model[4:].sort()
        measured = np.sort(rng.uniform(1.0, 20.0, size=3))
        got = match_pooled(model, measured)
        best = min(itertools.permutations(range(7), 3),
                   key=lambda idx: np.sum(np.log(model[list(idx)] / measured) ** 2))
        cost = np.sum(np.log(model[got] / measured) ** 2)
        assert cost == pytest.approx(np.sum(np.log(model[list(best)] / measured) ** 2), rel=1e-12)
        assert len(set(got.tolist())) == 3


def test_per_test_tension_prior_is_validated_and_bad_study_keys_are_named(tmp_path, no_computation):
    from jaxcable.io.kinds import load_calibration_study

    for field, value in (("prior_width", 0.0), ("frequency_sigma", float("nan"))):
        with pytest.raises(ValueError, match=f"per_test_tension.{field}="):
            jc.PerTestTension(**{field: value})
    for text, message in (('model = "4d"', "model='4d' is invalid"),
                          ("[per_test_tension]\nprior_width = -0.1", "per_test_tension.prior_width=-0.1"),
                          ("[per_test_tension]\nwidth = 0.1", "per_test_tension.width is an unknown key"),
                          ("per_test_tension = 0.05", "per_test_tension=0.05 is invalid: it must be a table"),
                          ('damping_holdout_n = ["low"]', "damping_holdout_n='low' is invalid"),
                          ("damping_holdout_n = 91.4", "damping_holdout_n=91.4 is invalid")):
        path = tmp_path / "study.toml"
        path.write_text(f'study = "calibration"\n{text}\n')
        with pytest.raises(ValueError, match=message.replace("(", r"\(")):
            load_calibration_study(path)
    with pytest.raises(ValueError, match="chain='3d' is invalid: give jaxcable.PlanarChain"):
        calibrate(Cable(), synthetic_placeholders(), FREE, chain="3d")
    with pytest.raises(ValueError, match="damping_holdout=91.4 is invalid: no measured mode at that tension"):
        calibrate(Cable(), synthetic_placeholders(), FREE, holdout=jc.Holdout(damping_tensions=[91.4]))
    for options, message in (({"weights": (1.0, -1.0)}, "weights=(1.0, -1.0) is invalid"),
                             ({"weights": (0.0, 0.0)}, "weights=(0.0, 0.0) is invalid"),
                             ({"starts": 0}, "starts=0 is invalid"), ({"max_steps": 1.5}, "max_steps=1.5 is invalid"),
                             ({"robust": 1}, "robust=1 is invalid"), ({"seed": -1}, "seed=-1 is invalid"),
                             ({"per_test_tension": 0.05}, "per_test_tension=0.05 is invalid")):
        with pytest.raises(ValueError, match="^" + re.escape(message)):
            jc.Fit(**options)
    with pytest.raises(ValueError, match="^fit=3 is invalid: give a jaxcable.Fit"):
        calibrate(Cable(), synthetic_placeholders(), FREE, fit=3)


def synthetic_placeholders():
    return ModalData([{"tension_n": 100.0, "measured_hz": 1.0 + i} for i in range(3)], "synthetic")


#: A 3-D synthetic test series: load-cell readings, each test's true tension factor exp(tau) and the modes
#: it "measured": (family, index) -- the lowest in-plane (raised by sag) and out-of-plane ones.
READINGS = (100.0, 180.0, 300.0)
LOG_FACTORS = (-0.06, 0.04, 0.02)
PICKED = (("in_plane", 0), ("out_of_plane", 0), ("out_of_plane", 1))
N3 = 8


def synthetic_3d():
    cable = Cable(axial_stiffness_n=6e5, mass_damping_1_s=0.4)
    truth = np.asarray(READINGS) * np.exp(LOG_FACTORS)
    sw = jc.spatial_sweep(cable, truth, segment_count=N3, count=4, torsion_count=0)
    families = {"in_plane": sw.in_plane, "out_of_plane": sw.out_of_plane}
    records = [{"tension_n": reading, "measured_hz": float(families[f].frequency_hz[k, i]),
                "measured_damping_ratio": float(families[f].damping_ratio[k, i])}
               for k, reading in enumerate(READINGS) for f, i in PICKED]
    return ModalData(records, "synthetic 3-D"), truth


@pytest.mark.slow
def test_3d_calibration_recovers_per_test_tensions_and_reports_families(tmp_path):
    """Synthetic 3-D data (in-plane and out-of-plane modes, each test at its own true tension): the 3-D
    fit with per-test tensions under a weak prior recovers EA, the damping and every test's tension, and
    says which family each measured mode matched; the planar fit cannot explain the same data."""
    from jaxcable.io.calibration_report import run_calibration
    from jaxcable.io.kinds import load_calibration_study

    data, truth = synthetic_3d()
    path = tmp_path / "modes.json"
    path.write_text(json.dumps({"modes": data.records()}))
    study = tmp_path / "study3d.toml"
    study.write_text(f'study = "calibration"\ndata = "{path}"\nsegment_count = {N3}\nstarts = 1\n'
                     'free = ["axial_stiffness_n", "mass_damping_1_s"]\nmodel = "3d"\noutlier_sets = 0\n'
                     "[per_test_tension]\nprior_width = 1.0\nfrequency_sigma = 1e-4\n[weights]\ndamping = 0.05\n")
    (tmp_path / "results").mkdir()
    out = run_calibration(load_calibration_study(study), tmp_path / "results")
    values = {name: p["value"] for name, p in out["parameters"].items()}
    assert values["axial_stiffness_n"] == pytest.approx(6e5, rel=1e-3)
    assert values["mass_damping_1_s"] == pytest.approx(0.4, rel=1e-3)
    fitted = np.array([t["cable_tension_n"] for t in out["tests"]])
    np.testing.assert_allclose(fitted, truth, rtol=1e-4)
    assert all(t["standard_error_n"] is not None for t in out["tests"])
    assert out["model"] == "3d" and out["per_test_tension"]["prior_width"] == 1.0
    for m, (family, _) in zip(out["modes"], PICKED * len(READINGS), strict=True):
        assert m["family"] == family
        assert m["model_hz"] == pytest.approx(m["measured_hz"], rel=1e-5)
    assert out["agreement"]["all"]["frequency_within_3pct"] == len(data)
    assert {p.suffix for p in (tmp_path / "results").iterdir()} == {".json", ".csv", ".png", ".toml"}
    planar = calibrate(Cable(), data, ("axial_stiffness_n", "mass_damping_1_s"), segment_count=N3,
                       fit=jc.Fit(starts=1, per_test_tension=jc.PerTestTension(1.0, 1e-4)))
    worst = np.nanmax(np.abs(planar.fit["model_hz"] / data.measured_hz - 1.0))
    assert worst > 0.05, worst  # the out-of-plane fundamental lies below every in-plane mode


def test_support_fields_can_be_freed_and_their_start_is_checked(tmp_path, no_computation):
    """Every elastic-support spring and damper is a calibration parameter (log-bounded, its unit stated);
    a start value outside its bounds is named before anything is computed."""
    from jaxcable.analyses.calibrate import PARAMETERS, check_free
    from jaxcable.io.kinds import load_calibration_study

    assert set(jc.SUPPORT_FIELDS) <= set(PARAMETERS)
    assert check_free(["left_support_z_stiffness_n_m"]) == ("left_support_z_stiffness_n_m",)
    assert PARAMETERS["right_support_rx_stiffness_n_m_rad"][4] == "N m/rad"
    path = tmp_path / "study.toml"
    path.write_text('study = "calibration"\nfree = ["right_support_x_stiffness_n_m"]\n'
                    "[start]\nright_support_x_stiffness_n_m = 1e12\n")
    with pytest.raises(ValueError, match=r"start.right_support_x_stiffness_n_m=1000000000000.0 is invalid"):
        load_calibration_study(path)


@pytest.mark.slow
def test_a_support_stiffness_is_recovered_from_synthetic_modes(tmp_path):
    """Synthetic in-plane modes of a cable whose right support gives axially (3e5 N/m, a series spring
    that lowers the sag raise): freeing that support's stiffness in a study file recovers it to 1e-6
    from a rigid (unset) start, and the calibrated cable file states it."""
    from jaxcable.io.calibration_report import run_calibration
    from jaxcable.io.kinds import load_calibration_study

    true = Cable(right_support_x_stiffness_n_m=3e5)
    records = []
    for tension in (150.0, 250.0, 350.0):
        md = jc.solve_modes(true, tension, N3, 3).modes
        records += [{"tension_n": tension, "measured_hz": float(md.frequency_hz[k])} for k in range(3)]
    path = tmp_path / "modes.json"
    path.write_text(json.dumps({"modes": records}))
    study = tmp_path / "support.toml"
    study.write_text(f'study = "calibration"\ndata = "{path}"\nsegment_count = {N3}\nstarts = 1\n'
                     'cable_file = "nominal"\nfree = ["right_support_x_stiffness_n_m"]\noutlier_sets = 0\n')
    (tmp_path / "results").mkdir()
    out = run_calibration(load_calibration_study(study), tmp_path / "results")
    fitted = out["parameters"]["right_support_x_stiffness_n_m"]
    assert fitted["value"] == pytest.approx(3e5, rel=1e-6) and fitted["unit"] == "N/m"
    cable_file = next((tmp_path / "results").glob("*.cable.toml"))
    assert jc.read_cable_file(str(cable_file)).cable.right_support_x_stiffness_n_m == pytest.approx(3e5, rel=1e-6)
