"""VLM-MPC (Long et al. 2026): a longitudinal MPC whose parameters come from the context."""
