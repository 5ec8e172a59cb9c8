"""Stored traced programs: a second process loads the program instead of tracing it, with the same
numbers to the bit; damaged files, transformations and unreproducible static values fall back safely."""

import json
import os
import subprocess
import sys

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxcable as jc
from jaxcable.runtime.programs import stored_program, stored_program_counts, stored_program_dir

_SCRIPT = """
import json, sys
import numpy as np
import jaxcable as jc
from jaxcable.runtime.programs import stored_program_counts
r = jc.solve_modes(jc.Cable(axial_damping_n_s=5.0), 350.0, 8, 3)
np.save(sys.argv[1], np.concatenate([np.asarray(r.modes.frequency_hz), np.asarray(r.modes.damping_ratio),
                                     np.atleast_1d(np.asarray(r.equilibrium.sag_m))]))
print(json.dumps(stored_program_counts()))
"""


def _run(tmp_path, name, **env):
    environ = {k: v for k, v in os.environ.items() if k not in ("JAX_COMPILATION_CACHE_DIR",
                                                               "JAXCABLE_NO_STORED_PROGRAMS")}
    environ.update(JAXCABLE_CACHE_DIR=str(tmp_path / "cache"), **env)
    out = tmp_path / f"{name}.npy"
    done = subprocess.run([sys.executable, "-c", _SCRIPT, str(out)], env=environ, capture_output=True, text=True,
                          timeout=600)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1]), np.load(out)


@pytest.mark.slow
def test_second_process_loads_the_program_and_gets_the_same_bits(tmp_path):
    first, values = _run(tmp_path, "first")
    assert first == {"exported": 1, "loaded": 0, "jit": 0}
    stored = list((tmp_path / "cache" / "jaxcable-programs").glob("*.jaxexport"))
    assert len(stored) == 1
    second, again = _run(tmp_path, "second")
    assert second == {"exported": 0, "loaded": 1, "jit": 0}
    np.testing.assert_array_equal(again, values)
    plain = jc.solve_modes(jc.Cable(axial_damping_n_s=5.0), 350.0, 8, 3)  # filter_jit in this process
    reference = np.concatenate([np.asarray(plain.modes.frequency_hz), np.asarray(plain.modes.damping_ratio),
                                np.atleast_1d(np.asarray(plain.equilibrium.sag_m))])
    np.testing.assert_array_equal(reference, values)
    stored[0].write_bytes(b"not a program")  # a damaged file is exported again and replaced
    third, repaired = _run(tmp_path, "third")
    assert third == {"exported": 1, "loaded": 0, "jit": 0}
    np.testing.assert_array_equal(repaired, values)
    assert stored[0].stat().st_size > 1000


@pytest.fixture
def program_folder(tmp_path, monkeypatch):
    monkeypatch.setenv("JAXCABLE_NO_STORED_PROGRAMS", "0")
    previous = jax.config.jax_compilation_cache_dir
    jax.config.update("jax_compilation_cache_dir", str(tmp_path))
    yield stored_program_dir()
    jax.config.update("jax_compilation_cache_dir", previous)


def _scaled(x, factor):
    return {"value": x * factor}


def test_transformed_calls_and_unreproducible_statics_use_plain_jit(program_folder):
    assert program_folder is not None
    program = stored_program(_scaled)
    before = stored_program_counts()
    np.testing.assert_array_equal(program(jnp.arange(3.0), 2.0)["value"], [0.0, 2.0, 4.0])
    assert stored_program_counts()["exported"] == before["exported"] + 1
    assert jax.grad(lambda x: program(x, 3.0)["value"].sum())(jnp.ones(2)).tolist() == [3.0, 3.0]
    with_function = stored_program(lambda x, f: {"value": f(x)})
    np.testing.assert_array_equal(with_function(jnp.arange(2.0), jnp.sin)["value"], jnp.sin(jnp.arange(2.0)))
    after = stored_program_counts()
    assert after["jit"] == before["jit"] + 2  # the grad call and the function-valued static
    assert after["exported"] == before["exported"] + 1


def test_switched_off_without_a_cache_folder(monkeypatch):
    monkeypatch.setenv("JAXCABLE_NO_STORED_PROGRAMS", "1")
    assert stored_program_dir() is None
    monkeypatch.setenv("JAXCABLE_NO_STORED_PROGRAMS", "0")
    previous = jax.config.jax_compilation_cache_dir
    try:
        jax.config.update("jax_compilation_cache_dir", None)
        assert stored_program_dir() is None
    finally:
        jax.config.update("jax_compilation_cache_dir", previous)
    assert jc.default_cache_dir({"JAXCABLE_NO_CACHE": "1"}) is None


def _checked(x):
    return {"value": eqx.error_if(x, x < 0, "negative")}


def test_equinox_checks_return_nan_only_inside_jaxcable_programs(program_folder, monkeypatch):
    """Issue 44: jaxcable's programs run equinox's checks as NaN; the same check in the user's own program,
    traced before or after, still raises, and importing jaxcable set no EQX_ON_ERROR for the process."""
    monkeypatch.delenv("EQX_ON_ERROR", raising=False)
    users = eqx.filter_jit(_checked)
    with pytest.raises(Exception, match="negative"):
        users(jnp.array(-1.0))
    ours = stored_program(_checked)
    assert np.isnan(ours(jnp.array(-1.0))["value"])
    assert np.isnan(stored_program(_checked)(jnp.array(-2.0))["value"])  # a new wrapper: the stored file
    with pytest.raises(Exception, match="negative"):
        users(jnp.array(-3.0))
    with pytest.raises(Exception, match="negative"):
        eqx.filter_jit(_checked)(jnp.array(-1.0))  # traced after jaxcable's, with the same shapes
    assert os.environ.get("EQX_ON_ERROR") is None


@pytest.mark.slow  # a fresh process (~10 s of imports)
def test_a_diffrax_solve_that_raises_still_raises_after_importing_jaxcable():
    script = """
import diffrax, jax.numpy as jnp
import jaxcable as jc
jc.solve_modes(jc.Cable(), 350.0, 6, 2)
term = diffrax.ODETerm(lambda t, y, args: -y)
try:
    diffrax.diffeqsolve(term, diffrax.Tsit5(), 0.0, 10.0, 0.01, jnp.array(1.0), max_steps=4)
except Exception as err:
    print("raised", type(err).__name__)
else:
    print("returned")
"""
    environ = {k: v for k, v in os.environ.items() if k != "EQX_ON_ERROR"}
    done = subprocess.run([sys.executable, "-c", script], env=environ, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip().startswith("raised"), done.stdout


def test_a_planted_pickle_is_never_loaded(program_folder, tmp_path):
    """Issue 44: a stored program is data; a file planted under a program's name that would run code when
    unpickled is treated as a miss, the program is exported again and the result is right."""
    import pickle

    marker = tmp_path / "pwned"

    class Payload:
        def __reduce__(self):
            return (open, (str(marker), "w"))

    stored_program(_scaled)(jnp.arange(3.0), 5.0)
    files = list(program_folder.glob("*.jaxexport"))
    assert files
    for path in files:
        path.write_bytes(pickle.dumps({"program": Payload(), "skeleton": Payload()}))
    before = stored_program_counts()
    np.testing.assert_array_equal(stored_program(_scaled)(jnp.arange(3.0), 5.0)["value"], [0.0, 5.0, 10.0])
    after = stored_program_counts()
    assert not marker.exists()
    assert after["exported"] == before["exported"] + 1 and after["loaded"] == before["loaded"]
    assert all(not path.read_bytes().startswith(b"\x80") for path in files)  # replaced, not a pickle


def test_a_stored_program_is_reloaded_from_data(program_folder):
    """The file holds one line of JSON (format, key, output structure) and the export; a new wrapper loads
    it and rebuilds the output structure (jaxcable Modules with static fields, None, tuples) with the same
    numbers."""
    import json

    first = stored_program(_modules)(jnp.arange(1.0, 4.0))
    path = next(program_folder.glob("*.jaxexport"))
    meta = json.loads(path.read_bytes().partition(b"\n")[0])
    assert meta["format"] == 2 and meta["key"] == path.stem
    before = stored_program_counts()
    again = stored_program(_modules)(jnp.arange(1.0, 4.0))
    assert stored_program_counts()["loaded"] == before["loaded"] + 1
    assert jax.tree.structure(again) == jax.tree.structure(first)
    assert again["disc"].end_condition == "clamped" and again["disc"].size == 7 and again["none"] is None
    for a, b in zip(jax.tree.leaves(again), jax.tree.leaves(first), strict=True):
        np.testing.assert_array_equal(a, b)


def _modules(x):
    from jaxcable.physics.model import discretise

    return {"cell": jc.LoadCell(scale=2.0 * x, offset_n=x[0]), "disc": discretise(5, size=7, end_condition="clamped"),
            "none": None, "pair": (x, x + 1.0)}
