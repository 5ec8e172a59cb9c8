import gc
import importlib

import jax
import pytest

jax.config.update("jax_enable_x64", True)


@pytest.fixture(autouse=True, scope="module")
def _release_compiled_programs():
    """Drop every compiled program after each test module.

    XLA:CPU maps each compiled program's code into memory regions of its own (~30-200 per program).  The
    whole suite compiles enough programs to pass Linux's default ``vm.max_map_count`` (65,530) and then
    crashes inside an XLA compile (measured: test_dynamics alone reaches ~20,000 maps).  Clearing the
    caches unmaps them; each module recompiles what it needs.
    """
    yield
    importlib.import_module("jaxcable.sweep")._PROGRAMS.clear()  # (jaxcable.sweep is also a function)
    jax.clear_caches()
    gc.collect()
