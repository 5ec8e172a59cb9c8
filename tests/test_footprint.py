"""The memory estimates (jaxcable.analyses.footprint) against XLA's own accounting of the compiled
programs (``memory_analysis``: arguments, outputs, temporaries): never below it, within a factor 3."""

import equinox as eqx
import jax.numpy as jnp
import pytest

import jaxcable as jc
from jaxcable.analyses import experiment, solve
from jaxcable.analyses.footprint import modes_bytes, response_bytes
from jaxcable.io.experiment_report import hammer_excitation

# Every case compiles a program of its own only to read XLA's accounting (~15 s each on a 2-core machine).
pytestmark = pytest.mark.slow


def _xla_bytes(fn, *args):
    compiled = eqx.filter_jit(fn).lower(*args).compile()
    analysis = getattr(compiled, "compiled", compiled).memory_analysis()
    return analysis.argument_size_in_bytes + analysis.output_size_in_bytes + analysis.temp_size_in_bytes


@pytest.mark.parametrize("segments", [12, 100])
def test_the_modes_estimate_bounds_the_compiled_program(segments):
    measured = _xla_bytes(solve._modes.__wrapped__, jc.Cable(), jnp.float64(300.0), jc.discretise(segments), 3)
    assert measured <= modes_bytes(segments, 3) <= 3 * measured


@pytest.mark.parametrize(("linear", "model"), [(True, "planar"), (False, "planar"), (True, "3d"), (False, "3d")],
                         ids=["linear", "nonlinear", "linear-3d", "nonlinear-3d"])
def test_the_response_estimate_bounds_the_compiled_program(linear, model):
    cable = jc.Cable(mass_damping_1_s=0.47)
    hammer, _ = hammer_excitation(cable, 8)
    rig = jc.Rig(0.1, 1000.0)
    test = jc.prepare_test(cable, 300.0, hammer, 8, rig, jc.LinearResponse() if linear else None,
                           chain=jc.SpatialChain() if model == "3d" else jc.PlanarChain())
    measured = _xla_bytes(experiment._test_program.__wrapped__, cable, jnp.float64(300.0), test.disc, hammer,
                          test.record, test.solver, 0, test.chain)
    estimate = response_bytes(8, rig.sample_count, linear, test.chain.width)
    assert measured <= estimate <= 3 * measured + 1000 * rig.sample_count
