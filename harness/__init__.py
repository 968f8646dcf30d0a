"""Test and bench harness: the real SITLs, fidelity flights, the built-in SITL in-process. The product never imports it."""
