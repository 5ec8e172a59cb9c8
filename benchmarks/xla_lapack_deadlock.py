"""Minimal standalone reproducer of the XLA:CPU deadlock of batched LAPACK kernels (no jaxcable).

jaxlib's CPU LAPACK kernels split a batch of matrices into chunks, schedule them on XLA's intra-op thread
pool and block their own thread until the chunks are done (``ParallelBatchMap`` in
jaxlib/cpu/lapack_kernels.cc).  Four independent batched QRs in one loop body are run concurrently by
the XLA:CPU thunk executor; when they hold every pool thread (a 2-core machine has two) none is left to
run the chunks they wait for, and the program never finishes: 0 % CPU, the main thread in
``tsl::BlockUntilReady``.  One or two QRs per body (``K=1`` or ``2``), or ``PJRT_NPROC=1`` (a pool of one
thread: the kernels run inline) complete in ~0.5 s.

Seen with jax/jaxlib 0.10.2 on a 2-core x86-64 machine (benchmarks/DECISIONS.md#lapack-hang): K = 4
hung 3 of 3 runs (60 s timeout); K = 1 and K = 2 finished in 0.53 and 0.58 s, and K = 4 with
``PJRT_NPROC=1`` in 0.69 s.  On a machine with more cores, raise K to the core count or beyond.

Usage: python benchmarks/xla_lapack_deadlock.py [K]    (prints "ok SECONDS" or never returns)
"""

import sys
import time

import jax
import jax.numpy as jnp

jax.config.update("jax_enable_x64", True)
K = int(sys.argv[1]) if len(sys.argv) > 1 else 4


@jax.jit
def iterate(xs):
    def body(i, xs):
        return tuple(jnp.linalg.qr(x)[0] * (1.0 + 1e-3 * i) + 1e-3 * j for j, x in enumerate(xs))

    return jax.lax.fori_loop(0, 100, body, xs)


if __name__ == "__main__":
    a = jax.random.normal(jax.random.key(0), (8, 600, 12))  # 8 matrices: large enough to be split
    start = time.time()
    jax.block_until_ready(iterate(tuple(a * (j + 1) for j in range(K))))
    print("ok", time.time() - start)
