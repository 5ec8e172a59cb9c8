"""The persistent compilation cache jaxcable turns on at import: where it goes, how it is moved or
switched off, and that a user's own JAX cache folder is left alone."""

import os
import subprocess
import sys
from pathlib import Path

import jax

import jaxcable as jc


def test_default_folder_follows_the_platform_and_the_environment():
    home = Path.home()
    assert jc.default_cache_dir({}, "linux") == home / ".cache" / "jaxcable" / "jax"
    assert jc.default_cache_dir({"XDG_CACHE_HOME": "/x"}, "linux") == Path("/x/jaxcable/jax")
    assert jc.default_cache_dir({}, "darwin") == home / "Library" / "Caches" / "jaxcable" / "jax"
    assert jc.default_cache_dir({"LOCALAPPDATA": "C:/L"}, "win32") == Path("C:/L/jaxcable/jax")
    assert jc.default_cache_dir({"JAXCABLE_CACHE_DIR": "/elsewhere"}, "linux") == Path("/elsewhere")
    assert jc.default_cache_dir({"JAXCABLE_CACHE_DIR": ""}, "linux") is None
    assert jc.default_cache_dir({"JAXCABLE_NO_CACHE": "1", "JAXCABLE_CACHE_DIR": "/e"}, "linux") is None
    assert jc.default_cache_dir({"JAXCABLE_NO_CACHE": "0"}, "linux") == home / ".cache" / "jaxcable" / "jax"


def test_a_folder_configured_for_jax_is_left_alone():
    """The test run sets JAX_COMPILATION_CACHE_DIR before importing jaxcable: it must still be in use."""
    assert jax.config.jax_compilation_cache_dir == os.environ["JAX_COMPILATION_CACHE_DIR"]


def _fresh_process(tmp_path, **env):
    environ = {k: v for k, v in os.environ.items() if k != "JAX_COMPILATION_CACHE_DIR"}
    environ.update(env, JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS="0")
    code = ("import jax, jax.numpy as jnp, jaxcable; jax.jit(lambda x: jnp.sin(x) * 3)(1.0).block_until_ready(); "
            "print(jax.config.jax_compilation_cache_dir)")
    out = subprocess.run([sys.executable, "-c", code], env=environ, capture_output=True, text=True, timeout=300,
                         cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    return out.stdout.strip()


def test_import_turns_the_cache_on_and_the_environment_moves_or_stops_it(tmp_path):
    folder = tmp_path / "cache"
    assert _fresh_process(tmp_path, JAXCABLE_CACHE_DIR=str(folder)) == str(folder)
    assert any(folder.iterdir())  # the compiled program was written there
    assert _fresh_process(tmp_path, JAXCABLE_NO_CACHE="1") == "None"
