"""VLM-CASE-MPC and the MPC baselines, as configurations of one receding-horizon problem."""
