"""Modal identification: LSCF against FRFs of known poles, and against the eigen-analysis through a
simulated hammer test."""

import re

import numpy as np
import pytest

import jaxcable as jc
from jaxcable.analyses.identify import FRF, identify_modes, lscf_poles, stabilisation


def _synthetic_frf(poles, residues, freq):
    s = 2j * np.pi * freq[:, None]
    h = sum(r[None, :] / (s - p) + np.conj(r)[None, :] / (s - np.conj(p)) for p, r in zip(poles, residues, strict=True))
    return FRF(freq, h, np.ones(h.shape), 0.0, 1e-3)


#: The 3-D modal test's record program (~45 s of compiling on a 2-core machine), shared by two tests: slow tier.
modal_test_3d = pytest.mark.slow


def test_lscf_recovers_known_poles():
    """FRFs that are exact sums of three continuous-time modes (two outputs): the stabilisation diagram's
    columns are those modes, frequencies to 1e-4 and damping ratios to 1 % (the z-domain model is not
    exactly rational in s; the extra poles of higher orders absorb the difference)."""
    freq = np.linspace(0.5, 25.0, 400)
    true = [(5.0, 0.01), (11.0, 0.005), (17.5, 0.02)]
    poles = [-z * 2 * np.pi * f + 1j * 2 * np.pi * f * np.sqrt(1 - z**2) for f, z in true]
    residues = [np.array([1.0, 0.5]), np.array([0.3 - 0.2j, -1.0]), np.array([2.0, 0.1j])]
    frf = _synthetic_frf(poles, residues, freq)
    found = lscf_poles(freq, frf.h, 30, 0.5 / 25.0)
    for p in poles:
        assert np.min(np.abs(found - p)) < 1e-4 * abs(p)
    modes = identify_modes(stabilisation(frf, (0.5, 25.0), range(6, 41, 2)))
    assert np.allclose(modes.frequency_hz, [f for f, _ in true], rtol=1e-4)
    assert np.allclose(modes.damping_ratio, [z for _, z in true], rtol=1e-2)


@pytest.fixture(scope="module")
def hammer_test():
    cable = jc.Cable(bending_damping_n_m2_s=2.8e-3, mass_damping_1_s=0.47)
    return jc.modal_test(cable, 350.0, jc.hammer(cable, 30, segment=7, peak_n=1.0), 30, solver=jc.LinearResponse())


def test_modal_test_identifies_the_eigen_analysis(hammer_test):
    """Linearised 4 s hammer test at 350 N, exponential window: the four modes in 1-25 Hz are found, each
    within 0.5 % in frequency and 10 % in damping ratio of the damped eigenvalues (and no other mode)."""
    model, found = hammer_test.model, hammer_test.identified
    in_band = np.asarray(model.frequency_hz) < 25.0
    assert found.frequency_hz.size == np.count_nonzero(in_band) == 4
    for i in np.nonzero(in_band)[0]:
        j = hammer_test.matched[i]
        assert j >= 0
        assert abs(found.frequency_hz[j] / float(model.frequency_hz[i]) - 1) < 0.005
        assert abs(found.damping_ratio[j] / float(model.damping_ratio[i]) - 1) < 0.10



def test_combination_tones_are_named_and_modes_are_not():
    model = [6.95, 10.13, 15.37, 20.51]
    assert jc.combination_tone(3.18, model) == "f2 - f1"
    assert jc.combination_tone(17.08, model) == "f1 + f2"
    assert jc.combination_tone(10.13, model) is None  # a mode itself
    assert jc.combination_tone(12.0, model) is None  # nothing adds up to it


def test_stable_columns_at_combination_frequencies_are_labelled():
    """A synthetic diagram whose FRF has the two modes and, like a nonlinear test, a third column at their
    difference: that column is reported as the combination tone f2 - f1, the modes are not."""
    freq = np.linspace(0.5, 25.0, 400)
    true = [(3.2, 0.01), (7.0, 0.01), (10.2, 0.005)]  # 3.2 = 10.2 - 7.0
    poles = [-z * 2 * np.pi * f + 1j * 2 * np.pi * f * np.sqrt(1 - z**2) for f, z in true]
    residues = [np.array([0.2, 0.1]), np.array([1.0, 0.5]), np.array([0.3, -1.0])]
    diagram = stabilisation(_synthetic_frf(poles, residues, freq), (0.5, 25.0), range(6, 41, 2))
    tones = jc.combination_columns(diagram, [7.0, 10.2])
    assert [t["combination"] for t in tones] == ["f2 - f1"]
    assert tones[0]["frequency_hz"] == pytest.approx(3.2, rel=1e-3) and tones[0]["stable_orders"] >= 3


def _spectral_peak(signal, sample_interval_s, f_k):
    """The frequency [Hz] of the largest peak within 10 % of ``f_k`` of the zero-padded, Hann-windowed
    spectrum of ``signal``."""
    spectrum = np.abs(np.fft.rfft(signal * np.hanning(signal.size), 64 * signal.size))
    freq = np.fft.rfftfreq(64 * signal.size, sample_interval_s)
    near = (freq > 0.9 * f_k) & (freq < 1.1 * f_k)
    return freq[near][np.argmax(spectrum[near])]


@modal_test_3d
def test_a_3d_modal_test_identifies_both_families_from_an_oblique_hit(hammer_test):
    """The 3-D chain hit at 45 degrees between vertical and horizontal (linearised, 4 s at 350 N), read by
    vertical and horizontal channels at both sensors:

    * its vertical channels are the planar test's response times cos 45 (the in-plane block is the
      planar model's; linearity), to 1e-8 relative;
    * the horizontal channels' spectral peaks lie within 0.5 % of the out-of-plane eigenfrequencies
      (symmetric modes at midspan, antisymmetric at 3.3 m);
    * the identification finds the four in-plane and the four out-of-plane modes in 1-25 Hz, each within
      0.5 % in frequency and 10 % in damping ratio of its family's eigenvalues -- although the
      antisymmetric modes of the two families lie within 0.2 % of each other."""
    cable = jc.Cable(bending_damping_n_m2_s=2.8e-3, mass_damping_1_s=0.47)
    test = jc.modal_test(cable, 350.0, jc.hammer(cable, 30, segment=7, peak_n=1.0, direction="oblique"), 30,
                         solver=jc.LinearResponse(), chain=jc.SpatialChain())
    response, planar = test.response, hammer_test.response
    directions = np.asarray(response.directions)
    vertical, horizontal = directions[:, 1] == 1.0, directions[:, 2] == 1.0
    assert np.count_nonzero(vertical) == np.count_nonzero(horizontal) == 2
    scaled = np.asarray(response.acceleration_m_s2)[:, vertical] * np.sqrt(2.0)
    reference = np.asarray(planar.acceleration_m_s2)
    assert np.max(np.abs(scaled - reference)) < 1e-8 * np.max(np.abs(reference))
    out_of_plane = test.out_of_plane
    model_f = np.asarray(out_of_plane.model.frequency_hz)
    kinds = np.asarray(out_of_plane.model.kind)
    signals = np.asarray(response.displacement_m)[:, horizontal]
    for k in range(4):
        peak = _spectral_peak(signals[:, 0 if kinds[k] == 0 else 1], 1e-3, model_f[k])
        assert abs(peak / model_f[k] - 1) < 0.005, (k, peak, model_f[k])
    antisymmetric = [float(test.model.frequency_hz[1]), float(model_f[1])]
    assert abs(antisymmetric[0] / antisymmetric[1] - 1) < 0.002, antisymmetric
    for model, found, matched in ((test.model, test.identified, test.matched),
                                  (out_of_plane.model, out_of_plane.identified, out_of_plane.matched)):
        in_band = np.asarray(model.frequency_hz) < 25.0
        assert found.frequency_hz.size == np.count_nonzero(in_band) == 4
        for i in np.nonzero(in_band)[0]:
            j = matched[i]
            assert j >= 0
            assert abs(found.frequency_hz[j] / float(model.frequency_hz[i]) - 1) < 0.005
            assert abs(found.damping_ratio[j] / float(model.damping_ratio[i]) - 1) < 0.10


@modal_test_3d
def test_modaltest_3d_command_reports_both_families(capsys, tmp_path):
    """``jaxcable modaltest --model 3d --hammer-direction oblique --linear --json`` (the configuration of
    the test above, so it reuses its compiled program): the JSON names the model, the channels each family
    was identified from and the family of every model mode, every mode in 1-25 Hz of both families is
    identified within 0.5 %, and the figure (a stabilisation diagram per family) is written."""
    import json

    from jaxcable.cli import main

    plot = tmp_path / "stab3d.png"
    code = main(["modaltest", "--cable", "nominal", "--tension", "350", "--bending-damping", "2.8e-3",
                 "--mass-damping", "0.47", "--hammer-segment", "7", "--model", "3d", "--hammer-direction", "oblique",
                 "--linear", "--json", "--plot", str(plot)])
    assert code == 0
    out = json.loads(capsys.readouterr().out)
    assert out["chain_model"] == "3d" and out["excitation"]["direction_name"] == "oblique"
    assert [c["direction_name"] for c in out["channels"]] == ["vertical", "vertical"]
    family = out["out_of_plane"]
    assert [c["direction_name"] for c in family["channels"]] == ["horizontal", "horizontal"]
    assert {m["kind"] for m in out["model"]} == {"symmetric", "antisymmetric"}
    assert {m["kind"] for m in family["model"]} == {"out_of_plane_symmetric", "out_of_plane_antisymmetric"}
    for mode in out["model"] + family["model"]:
        assert abs(mode["frequency_error"]) < 0.005, mode
    assert len(out["model"]) == len(family["model"]) == 4
    assert plot.stat().st_size > 10_000


def test_a_bad_identification_is_named_before_anything_runs():
    """`Identification` validates each field when built; `modal_test` names a band above Nyquist and a
    value that is not an `Identification`, before it simulates."""
    for options, message in (({"band_hz": (5.0, 2.0)}, "band_hz=(5.0, 2.0) is invalid"),
                             ({"orders": ()}, "orders=() is invalid"),
                             ({"window_decay_1_s": -1.0}, "window_decay_1_s=-1.0 is invalid"),
                             ({"model_count": 0}, "model_count=0 is invalid")):
        with pytest.raises(ValueError, match="^" + re.escape(message)):
            jc.Identification(**options)
    cable = jc.Cable(mass_damping_1_s=0.47)
    ham = jc.hammer(cable, 8, segment=3)
    with pytest.raises(ValueError, match=r"^band_hz=\(1.0, 600.0\) is invalid"):
        jc.modal_test(cable, 350.0, ham, 8, identification=jc.Identification((1.0, 600.0)))
    with pytest.raises(ValueError, match="^identification=.* is invalid: give a jaxcable.Identification"):
        jc.modal_test(cable, 350.0, ham, 8, identification=(1.0, 25.0))
