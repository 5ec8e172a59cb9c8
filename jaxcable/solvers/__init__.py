"""How to answer: block-tridiagonal linear algebra (`ChainSolver`), equilibrium, linearisation and modes,
excitations and their initial states, time integration — each for one unbatched configuration, un-jitted.
"""
