"""Analysis of stored runs: figures built from what is on disk, never from a simulation."""
