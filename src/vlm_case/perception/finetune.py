"""LoRA fine-tuning of Qwen3-VL on a dataset folder (``vlm-case vlm finetune``).

The paper's recipe is the default (:class:`FinetuneConfig`): rank 16, alpha 32, the query
and value projections of the language model's last twelve decoder layers, 2,000 optimizer
steps at 1e-4 with a batch of one frame accumulated over eight, loss on the answer only.

1. Load the checkpoint (bf16 on a GPU that has it; optionally 4-bit NF4 with the vision
   tower and the output head kept unquantised) and wrap it with the adapter.
2. Walk the training split in a seeded order, one frame per forward pass, accumulating the
   answer-only cross-entropy over ``grad_accumulation`` frames per AdamW step.
3. Every ``eval_every`` steps (and at the end) read the validation frames with constrained
   decoding through the one evaluation path (:mod:`vlm_case.perception.evaluate`); the
   adapter with the best all-fields accuracy is written to ``OUT/best``.
4. After each evaluation write ``OUT/last`` (adapter, optimizer and step) atomically: the same
   command run again resumes from it, and the resumed run matches an uninterrupted one
   (the order and dropout are seeded per step).

``OUT/history.jsonl`` holds the loss and validation accuracy over the steps and
``OUT/finetune.json`` the settings and the outcome.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import IO, Any

import numpy as np

from vlm_case.context.backends.base import BackendError
from vlm_case.context.backends.config import TransformersConfig
from vlm_case.context.backends.vlm_model import VlmProcessor, load_model, load_processor
from vlm_case.dataset.records import LabelledFrame, load_split
from vlm_case.perception.config import FinetuneConfig
from vlm_case.perception.evaluate import evaluate, read_frame_image
from vlm_case.perception.finetune_folder import (
    FORMAT,
    RUN_FILE,
    append_history,
    load_last,
    plan_out,
    prepare_out,
    replace_folder,
    save_last,
    write_json,
)
from vlm_case.perception.lora_targets import lora_target_modules
from vlm_case.perception.vlm_examples import training_example
from vlm_case.validation import InvalidInputError, UnavailableError

PAPER_RECIPE = FinetuneConfig()
"""The paper's fine-tuning recipe (the defaults)."""


@dataclass(frozen=True)
class FinetuneReport:
    """What a fine-tuning run did.

    Attributes:
        out: the run's folder (the adapter to use is ``out / "best"``).
        steps: optimizer steps done in all (resumed runs included).
        resumed_from: the step this invocation started from (0: a fresh run).
        best_step, best_val_accuracy: the kept adapter's step and validation all-fields
            accuracy.
        final_loss: the mean answer loss over the last logged steps.
        seconds: this invocation's wall time.
    """

    out: Path
    steps: int
    resumed_from: int
    best_step: int
    best_val_accuracy: float
    final_loss: float
    seconds: float

    @property
    def adapter(self) -> Path:
        """The best adapter's folder."""
        return self.out / "best"


def _torch() -> Any:
    try:
        import peft  # noqa: F401
        import torch
    except ImportError:
        raise UnavailableError(
            "fine-tuning needs PyTorch, transformers and peft: pip install 'vlm-case[vlm]'"
        ) from None
    return torch


def _identity(model: str, data: Path, settings: FinetuneConfig) -> dict[str, Any]:
    return {"format": FORMAT, "model": model, "data": str(Path(data).resolve()), **asdict(settings)}


def _quantization(settings: FinetuneConfig, torch: Any) -> Any:
    if not settings.quantize_4bit:
        return None
    if not torch.cuda.is_available():
        raise UnavailableError("4-bit QLoRA needs a CUDA GPU (bitsandbytes)")
    try:
        import bitsandbytes  # noqa: F401
        from transformers import BitsAndBytesConfig
    except ImportError:
        raise UnavailableError("4-bit QLoRA needs bitsandbytes: pip install bitsandbytes") from None
    return BitsAndBytesConfig(
        load_in_4bit=True,
        bnb_4bit_quant_type="nf4",
        bnb_4bit_use_double_quant=True,
        bnb_4bit_compute_dtype=torch.bfloat16,
        llm_int8_skip_modules=["visual", "lm_head"],
    )


def _adapted_model(model_id: str, settings: FinetuneConfig, torch: Any) -> Any:
    from peft import LoraConfig, get_peft_model, prepare_model_for_kbit_training

    torch.manual_seed(settings.seed)
    base = load_model(
        model_id,
        device=settings.device,
        dtype=settings.dtype,
        quantization=_quantization(settings, torch),
    )
    targets = lora_target_modules(base, settings.last_layers)
    if settings.quantize_4bit:
        base = prepare_model_for_kbit_training(
            base, use_gradient_checkpointing=settings.gradient_checkpointing
        )
    elif settings.gradient_checkpointing:
        base.gradient_checkpointing_enable()
        base.enable_input_require_grads()
    lora = LoraConfig(
        r=settings.rank,
        lora_alpha=settings.alpha,
        lora_dropout=settings.dropout,
        target_modules=targets,
        bias="none",
    )
    return get_peft_model(base, lora)


def learning_rate_at(step: int, settings: FinetuneConfig) -> float:
    """The rate of optimizer step ``step`` (from 0): a linear warm-up, then a cosine decay
    to zero at the last step (the paper gives the peak rate, not a schedule; this is the
    usual one of LoRA recipes)."""
    if step < settings.warmup_steps:
        return settings.learning_rate * (step + 1) / (settings.warmup_steps + 1)
    span = max(settings.steps - settings.warmup_steps, 1)
    progress = (step - settings.warmup_steps) / span
    return settings.learning_rate * 0.5 * (1.0 + math.cos(math.pi * progress))


def _frame_order(count: int, seed: int, epoch: int) -> np.ndarray:
    return np.random.default_rng([seed, epoch]).permutation(count)


def _validate(model: Any, processor: VlmProcessor, frames: list[LabelledFrame]) -> float:
    from vlm_case.context.backends.transformers_vlm import TransformersBackend

    model.eval()
    reader = TransformersBackend(
        TransformersConfig(max_pixels=processor.max_pixels), model=model, processor=processor
    )
    accuracy = evaluate(reader, frames).all_fields_accuracy
    model.train()
    return accuracy


@dataclass
class _Training:
    """Where a fine-tuning run stands: its step, the best validation so far, the loss
    history not yet written, and every step's loss."""

    step: int = 0
    best_step: int = 0
    best_accuracy: float = -1.0
    history: list[dict[str, Any]] = field(default_factory=list)
    losses: list[float] = field(default_factory=list)


def _optimizer_step(
    model: Any,
    optimizer: Any,
    processor: VlmProcessor,
    train_frames: list[LabelledFrame],
    state: _Training,
    settings: FinetuneConfig,
    torch: Any,
) -> float:
    """One optimizer step over ``grad_accumulation`` frames of the seeded order; its loss."""
    torch.manual_seed(settings.seed * 1_000_003 + state.step)  # dropout, as if never resumed
    for group in optimizer.param_groups:
        group["lr"] = learning_rate_at(state.step, settings)
    device = next(model.parameters()).device
    total = 0.0
    for micro in range(settings.grad_accumulation):
        position = state.step * settings.grad_accumulation + micro
        epoch, index = divmod(position, len(train_frames))
        frame = train_frames[int(_frame_order(len(train_frames), settings.seed, epoch)[index])]
        example = training_example(processor, read_frame_image(frame), frame.context)
        batch = {key: value.to(device) for key, value in example.items()}
        loss = model(**batch).loss / settings.grad_accumulation
        loss.backward()
        total += float(loss.detach())
    optimizer.step()
    optimizer.zero_grad(set_to_none=True)
    return total


def _checkpoint(
    out: Path,
    model: Any,
    optimizer: Any,
    processor: VlmProcessor,
    val_frames: list[LabelledFrame],
    state: _Training,
    torch: Any,
) -> float:
    """Validate, keep the best adapter, write the history and the resumable last state;
    the validation accuracy."""
    accuracy = _validate(model, processor, val_frames)
    if accuracy > state.best_accuracy:
        state.best_step, state.best_accuracy = state.step, accuracy
        replace_folder(out / "best", model.save_pretrained)
    # History first: lines past the checkpoint are dropped when resuming.
    append_history(out, state.history)
    state.history = []
    save_last(out, model, optimizer, state.step, state.best_step, state.best_accuracy, torch)
    return accuracy


def finetune(
    model_id: str,
    data: Path,
    out: Path,
    settings: FinetuneConfig = PAPER_RECIPE,
    overwrite: bool = False,
    progress: IO[str] | None = None,
) -> FinetuneReport:
    """Fine-tune a LoRA adapter on ``data``'s train split, selected on its val split.

    1. Read the splits and decide what to do with the output folder (nothing is touched
       yet: a folder this tool did not write is refused).
    2. Load the processor and the base model with a fresh adapter, then prepare (or resume
       from) the output folder, so a bad model leaves the folder as it was.
    3. Step the optimizer; validate and checkpoint every ``eval_every`` steps and at the end.
    4. Write the run's summary.

    Raises:
        InvalidInputError: bad data or output folder.
        UnavailableError: a missing library, or 4-bit without a GPU.
        BackendError: the checkpoint cannot be loaded.
    """
    torch = _torch()
    started = time.perf_counter()
    out = Path(out)
    # 1. The splits and the output folder.
    train_frames = load_split(data, "train")
    val_frames = load_split(data, "val")[: settings.val_frames]
    if not train_frames or not val_frames:
        raise InvalidInputError(f"{data}: the train and val splits must hold frames")
    identity = _identity(model_id, data, settings)
    plan = plan_out(out, identity, overwrite)  # refuses a foreign folder; touches nothing
    # 2. The model with its adapter (loaded before the folder is touched), and the optimizer.
    processor = load_processor(model_id, settings.max_pixels)
    model = _adapted_model(model_id, settings, torch)
    resume = prepare_out(out, identity, plan)
    trainable = [p for p in model.parameters() if p.requires_grad]
    optimizer = torch.optim.AdamW(trainable, lr=settings.learning_rate, weight_decay=0.0)
    state = _Training()
    if resume:
        state.step, state.best_step, state.best_accuracy = load_last(out, model, optimizer, torch)
    resumed_from = state.step
    model.train()
    # 3. Train, validating and checkpointing as it goes.
    while state.step < settings.steps:
        total = _optimizer_step(model, optimizer, processor, train_frames, state, settings, torch)
        state.step += 1
        state.losses.append(total)
        record: dict[str, Any] = {"step": state.step, "loss": total}
        state.history.append(record)
        if state.step % settings.eval_every == 0 or state.step == settings.steps:
            record["val_all_fields_accuracy"] = _checkpoint(
                out, model, optimizer, processor, val_frames, state, torch
            )
        _report(
            progress,
            settings,
            state.step,
            state.losses,
            record,
            state.best_step,
            state.best_accuracy,
            started,
            resumed_from,
        )
    # 4. The summary.
    final_loss = float(np.mean(state.losses[-20:])) if state.losses else float("nan")
    report = FinetuneReport(
        out,
        state.step,
        resumed_from,
        state.best_step,
        state.best_accuracy,
        final_loss,
        time.perf_counter() - started,
    )
    write_json(
        out / RUN_FILE,
        {
            "identity": identity,
            "status": "done",
            "steps": state.step,
            "best_step": state.best_step,
            "best_val_all_fields_accuracy": state.best_accuracy,
            "train_frames": len(train_frames),
            "val_frames": len(val_frames),
        },
    )
    return report


def _report(
    stream: IO[str] | None,
    settings: FinetuneConfig,
    step: int,
    losses: list[float],
    record: dict[str, Any],
    best_step: int,
    best: float,
    started: float,
    resumed_from: int,
) -> None:
    if stream is None:
        return
    evaluated = "val_all_fields_accuracy" in record
    if not evaluated and step % 10 and step != resumed_from + 1:
        return
    done = step - resumed_from
    per_step = (time.perf_counter() - started) / max(done, 1)
    remaining = per_step * (settings.steps - step)
    line = (
        f"step {step}/{settings.steps}  loss {np.mean(losses[-10:]):.4f}  "
        f"{per_step:.2f} s/step  ETA {remaining / 60:.1f} min"
    )
    if evaluated:
        line += (
            f"  val all-fields {100 * record['val_all_fields_accuracy']:.2f} % "
            f"(best {100 * best:.2f} % at step {best_step})"
        )
    print(line, file=stream, flush=True)


def merge_adapter(model_id: str, adapter: Path, out: Path, device: str = "cpu") -> Path:
    """The base checkpoint with the adapter folded into its weights, saved as a checkpoint
    (with the tokenizer and image processor), for servers or tools without LoRA support."""
    _torch()
    model = load_model(model_id, str(adapter), device=device, dtype="auto")
    merged = model.merge_and_unload()
    processor = load_processor(model_id, TransformersConfig().max_pixels)

    def write(folder: Path) -> None:
        merged.save_pretrained(folder)
        processor.tokenizer.save_pretrained(folder)
        processor.image_processor.save_pretrained(folder)

    try:
        replace_folder(Path(out), write)
    except OSError as error:
        raise BackendError(f"cannot write the merged model to {out}: {error}") from None
    return Path(out)
