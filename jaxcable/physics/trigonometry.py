"""The segments' cosines, sines and orientations, each computed once per evaluation.

XLA:CPU fuses a cheap elementwise producer into every kernel that reads it and recomputes it there, element
by element.  The joints, their rates and the transpose that turns joint forces into generalised forces read
the segments' cos and sin (and, in 3-D, their orientation quaternions and the joints' relative rotations)
in many kernels, so each value was computed again in each of them; `sincos` and `materialised` compute
each once, which halves the vector field's instructions (benchmarks/DECISIONS.md#xla-cpu-layout).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

__all__ = ["sincos", "materialised"]


def _unfusable(stacked):
    # a conditional on a predicate XLA cannot fold (an optimisation barrier hides that it is True) is a
    # boundary XLA:CPU does not fuse across: its result is written to memory once.  The untaken branch
    # differs from the taken one only so that XLA does not merge the two and drop the conditional.
    return jax.lax.cond(jax.lax.optimization_barrier(jnp.array(True)), lambda a: a, lambda a: a + 0.0, stacked)


@jax.custom_jvp
def _materialised_stack(stacked):
    return jax.lax.platform_dependent(stacked, cpu=_unfusable, default=lambda a: a)


@_materialised_stack.defjvp
def _materialised_stack_jvp(primals, tangents):
    return _materialised_stack(*primals), tangents[0]


def materialised(*arrays):
    """``arrays`` (equal shapes) unchanged, computed once into memory before anything reads them on XLA:CPU
    (where they would otherwise be recomputed inside each kernel that reads them); on other backends the
    arrays themselves.  Bit for bit the identity, at any order of differentiation and under `jax.vmap`;
    its derivative passes the tangents through."""
    stacked = _materialised_stack(jnp.stack(arrays))
    return tuple(stacked[i] for i in range(len(arrays)))


@jax.custom_jvp
def sincos(angle_rad):
    """``(cos angle, sin angle)`` of ``angle_rad`` (any shape) [rad], computed once (`materialised`), with
    the derivative ``(-sin, cos) d angle`` written on those values, so that derivatives of any order read
    them instead of evaluating cos and sin again."""
    return materialised(jnp.cos(angle_rad), jnp.sin(angle_rad))


@sincos.defjvp
def _sincos_jvp(primals, tangents):
    (angle,), (d_angle,) = primals, tangents
    cosine, sine = sincos(angle)
    return (cosine, sine), (-sine * d_angle, cosine * d_angle)
