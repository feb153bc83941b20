"""Settings of the perception commands: training the embedded classifier
(``vlm-case classifier train``) and fine-tuning the VLM reader (``vlm-case vlm finetune``).

Neither is a section of a run's configuration tree: they describe a training run, which saves
them beside the weights it writes.
"""

from __future__ import annotations

from vlm_case.context.backends.config import TransformersConfig
from vlm_case.validation import ConfigError, count, non_negative, positive, settings, within


@settings
class ClassifierTrainingConfig:
    """How the classifier is trained.

    Attributes:
        epochs: passes over the training split.
        batch_size: frames per step.
        learning_rate: AdamW's peak rate (cosine decay to 0 over the epochs).
        weight_decay: AdamW's weight decay.
        seed: seeds the initial weights, the order and the mirroring.
        threads: PyTorch threads (0: PyTorch's default).
    """

    epochs: int = count(30, 1)
    batch_size: int = count(64, 1)
    learning_rate: float = positive(3e-3)
    weight_decay: float = non_negative(1e-4)
    seed: int = count(0, 0)
    threads: int = count(0, 0)


@settings
class FinetuneConfig:
    """How the adapter is trained (defaults: the paper's recipe).

    Attributes:
        steps: optimizer steps.
        learning_rate: AdamW's peak rate, reached after the warm-up, then a cosine decay to
            zero (:func:`learning_rate_at`).
        warmup_steps: linear warm-up from 0.
        grad_accumulation: frames per optimizer step (one frame per forward pass).
        rank, alpha, dropout: the LoRA update's rank, scaling and dropout.
        last_layers: how many of the language model's last decoder layers are adapted.
        eval_every: steps between validations (and checkpoints).
        val_frames: validate on the first this many validation frames (None: all).
        max_pixels: frames are scaled to at most this many pixels.
        quantize_4bit: QLoRA: the base weights in 4-bit NF4 (needs a CUDA GPU and
            bitsandbytes); the vision tower and the output head stay unquantised.
        gradient_checkpointing: recompute activations in the backward pass (less memory).
        dtype: the base weights' type (``auto``: bfloat16 on a GPU that has it).
        device: ``auto``, ``cpu``, ``cuda`` or ``cuda:N``.
        seed: seeds the adapter's initial weights, the frame order and the dropout.
    """

    steps: int = count(2000, 1)
    learning_rate: float = positive(1e-4)
    warmup_steps: int = count(50, 0)
    grad_accumulation: int = count(8, 1)
    rank: int = count(16, 1)
    alpha: float = positive(32.0)
    dropout: float = within(0.05, 0.0, 1.0, high_inclusive=False)
    last_layers: int = count(12, 1)
    eval_every: int = count(250, 1)
    val_frames: int | None = None
    max_pixels: int = 1280 * 720
    quantize_4bit: bool = False
    gradient_checkpointing: bool = False
    dtype: str = "auto"
    device: str = "auto"
    seed: int = 0

    def __post_init__(self) -> None:
        if self.val_frames is not None and self.val_frames < 1:
            raise ConfigError(f"val_frames: expected >= 1 or none, got {self.val_frames}")
        # The device, dtype and pixel limit are checked as the backend checks them.
        TransformersConfig(device=self.device, dtype=self.dtype, max_pixels=self.max_pixels)
