"""Stored traced programs: a second process loads the program instead of tracing it, with the same
numbers to the bit; damaged files, transformations and unreproducible static values fall back safely."""

import json
import os
import subprocess
import sys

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
