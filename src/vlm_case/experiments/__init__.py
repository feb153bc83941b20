"""Experiments above the closed loop: the MPC solver benchmark (sweeps and the store follow)."""
