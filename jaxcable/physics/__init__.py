"""What the world is: the cable's parameters, the segment chain's kinematics, energy, dissipation and mass,
and the test rig (record, sensors, end condition) — one unbatched configuration, no solving, no I/O.

A 3-D chain, elastic supports and a pole are new modules here; nothing above changes shape."""
