"""Perception models on the scene-context dataset: training the embedded classifier, and one
evaluation path (the paper's Table 1) for any context backend."""
