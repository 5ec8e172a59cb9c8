"""The calibration's outlier test: a tension set whose load-cell reading is wrong is found, named and
predicted while the rest is fitted to the truth; on consistent data nothing is set aside."""

import numpy as np

from jaxcable import Cable
from jaxcable.analyses.calibrate import predict
from jaxcable.analyses.measurements import ModalData
from jaxcable.analyses.outliers import calibrate_with_outliers

TRUE = {"axial_stiffness_n": 6e5, "tension_scale": 1.02, "mass_damping_1_s": 0.4}
N = 8


def _data(wrong_tension_n=None, noise_f=0.002, seed=3):
    cable = Cable(axial_stiffness_n=TRUE["axial_stiffness_n"], mass_damping_1_s=TRUE["mass_damping_1_s"])
    tensions = np.repeat([120.0, 160.0, 200.0, 300.0, 420.0], 3)
    # the set at `wrong_tension_n` was really measured at 60 % of its reading
    true_reading = np.where(tensions == wrong_tension_n, 0.6 * tensions, tensions)
    base = ModalData([{"tension_n": t, "measured_hz": 1.0} for t in true_reading], "synthetic")
    fit = predict(cable, base, N, TRUE["tension_scale"], 0.0)
    rng = np.random.default_rng(seed)
    return ModalData([{"tension_n": t, "measured_hz": f * (1 + noise_f * rng.standard_normal()),
                       "measured_damping_ratio": z} for t, f, z in zip(tensions, fit["model_hz"],
                                                                       fit["model_damping_ratio"], strict=True)],
                     "synthetic")


def test_a_wrongly_read_set_is_found_and_the_rest_is_fitted_to_the_truth():
    data = _data(wrong_tension_n=200.0)
    cal, found = calibrate_with_outliers(Cable(), data, tuple(TRUE), segment_count=N, robust=False, starts=1)
    assert [o.tension_n for o in found] == [200.0]
    assert found[0].prediction_error > 0.05 and "200 N set" in found[0].describe()
    held = cal.fit["holdout"]
    assert held.sum() == 3 and np.all(data.tension_n[held] == 200.0)
    np.testing.assert_allclose(cal.values, [TRUE[name] for name in cal.free], rtol=0.05)
    err = np.abs(cal.fit["model_hz"] / data.measured_hz - 1)
    assert np.all(err[~held] < 0.01) and np.max(err[held]) > 0.05

    clean, none = calibrate_with_outliers(Cable(), _data(), tuple(TRUE), segment_count=N, robust=False, starts=1)
    assert none == [] and not clean.fit["holdout"].any()
    np.testing.assert_allclose(clean.values, [TRUE[name] for name in clean.free], rtol=0.05)
