"""Perception models on the scene-context dataset: training the embedded classifier
(:mod:`~vlm_case.perception.train`), fine-tuning the Qwen3-VL reader with LoRA
(:mod:`~vlm_case.perception.finetune`), and one evaluation path for any context backend
(:mod:`~vlm_case.perception.evaluate`: the paper's Table 1). Their settings are
:mod:`~vlm_case.perception.config`.
"""
