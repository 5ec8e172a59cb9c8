"""What users ask: validated, jitted entry points; the one batching engine and the sweeps, convergence
studies and calibration built on it; virtual modal tests and identification; measured data; continuum
theory for validation."""
