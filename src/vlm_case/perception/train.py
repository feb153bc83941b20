"""Training the embedded classifier with PyTorch (the ``train`` extra), exported for NumPy.

1. Load the train and validation splits, each frame resized once to the network's input.
2. Train the network of :mod:`vlm_case.context.backends.classifier_net` (with batch
   normalisation) with AdamW and a cosine schedule on the summed cross-entropy of the four
   heads; frames are mirrored at random (no label depends on left and right).
3. After every epoch, score the validation split; keep the epoch with the best all-fields
   accuracy (the paper keeps its best LoRA checkpoint the same way).
4. Fold the batch normalisation into the convolutions and write the NumPy weights file;
   check that NumPy and PyTorch agree on the validation frames before writing.

Seeded: the same data, seed and thread count give the same weights.
"""

from __future__ import annotations

import itertools
import json
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import numpy as np

from vlm_case.context.backends.classifier_net import (
    CHANNELS,
    FORMAT,
    FORMAT_VERSION,
    GRID,
    HIDDEN,
    INPUT_SIZE,
    LABELS,
    ClassifierWeights,
    forward,
)
from vlm_case.perception.config import ClassifierTrainingConfig
from vlm_case.perception.frames import FrameSet, load_frames
from vlm_case.user_files import read_text_file
from vlm_case.validation import UnavailableError


def _manifest(data: Path) -> dict[str, Any] | None:
    """The dataset folder's ``dataset.json`` (how its frames were rendered), if it has one."""
    try:
        text = read_text_file(Path(data) / "dataset.json", "dataset manifest", max_bytes=1 << 20)
        manifest = json.loads(text)
    except (ValueError, RecursionError):  # ConfigError is a ValueError: unreadable, too big
        return None
    return manifest if isinstance(manifest, dict) else None


def _torch() -> Any:
    try:
        import torch
    except ImportError:
        raise UnavailableError(
            "training the classifier needs PyTorch: pip install 'vlm-case[train]'"
        ) from None
    return torch


@dataclass(frozen=True)
class TrainingReport:
    """What a training run did."""

    weights: Path
    epochs: int
    best_epoch: int
    val_all_fields_accuracy: float
    val_field_accuracy: dict[str, float]
    train_frames: int
    val_frames: int
    seconds: float


def _network(torch: Any) -> Any:
    nn = torch.nn

    class Net(nn.Module):  # type: ignore[misc,name-defined]
        def __init__(self) -> None:
            super().__init__()
            layers: list[Any] = []
            for c_in, c_out in itertools.pairwise(CHANNELS):
                layers += [
                    nn.Conv2d(c_in, c_out, 3, stride=2, padding=1, bias=False),
                    nn.BatchNorm2d(c_out),
                    nn.ReLU(),
                ]
            self.features = nn.Sequential(*layers)
            self.pool = nn.AdaptiveAvgPool2d(GRID)
            self.hidden = nn.Linear(CHANNELS[-1] * GRID[0] * GRID[1], HIDDEN)
            self.heads = nn.ModuleDict(
                {name: nn.Linear(HIDDEN, len(labels)) for name, labels in LABELS.items()}
            )

        def forward(self, x: Any) -> dict[str, Any]:
            features = self.pool(self.features(x)).flatten(1)
            hidden = torch.relu(self.hidden(features))
            return {name: head(hidden) for name, head in self.heads.items()}

    return Net()


def _batches(torch: Any, frames: FrameSet, mean: Any, std: Any) -> Any:
    """All frames as a normalised float tensor N x 3 x H x W."""
    x = torch.from_numpy(frames.images).permute(0, 3, 1, 2).float() / 255.0
    return (x - mean[None, :, None, None]) / std[None, :, None, None]


def _accuracy(
    torch: Any, model: Any, inputs: Any, frames: FrameSet
) -> tuple[float, dict[str, float]]:
    model.eval()
    with torch.no_grad():
        hits = {}
        outputs = [model(inputs[i : i + 256]) for i in range(0, len(inputs), 256)]
        every = np.ones(len(frames), dtype=bool)
        for name in LABELS:
            predicted = torch.cat([o[name] for o in outputs]).argmax(1).numpy()
            right = predicted == frames.labels[name]
            hits[name] = float(right.mean())
            every &= right
    return float(every.mean()), hits


def export_weights(
    torch: Any, model: Any, mean: Any, std: Any, meta: dict[str, Any]
) -> ClassifierWeights:
    """The trained network as NumPy weights, batch normalisation folded into the convolutions."""
    arrays: dict[str, np.ndarray] = {}
    layers = list(model.features)
    for i in range(len(CHANNELS) - 1):
        conv, norm = layers[3 * i], layers[3 * i + 1]
        scale = norm.weight / torch.sqrt(norm.running_var + norm.eps)
        weight = conv.weight * scale[:, None, None, None]
        bias = norm.bias - norm.running_mean * scale
        arrays[f"conv{i}.weight"] = weight.detach().numpy()
        arrays[f"conv{i}.bias"] = bias.detach().numpy()
    arrays["hidden.weight"] = model.hidden.weight.detach().numpy()
    arrays["hidden.bias"] = model.hidden.bias.detach().numpy()
    for name in LABELS:
        arrays[f"head.{name}.weight"] = model.heads[name].weight.detach().numpy()
        arrays[f"head.{name}.bias"] = model.heads[name].bias.detach().numpy()
    arrays["input.mean"] = mean.numpy()
    arrays["input.std"] = std.numpy()
    raw: dict[str, np.ndarray] = {"meta": np.array(json.dumps(meta)), **arrays}
    return ClassifierWeights.from_arrays(raw, "exported weights")


@dataclass(frozen=True)
class _Step:
    """What one training step updates: the network, its optimiser and schedule, the loss."""

    model: Any
    optimiser: Any
    schedule: Any
    loss_function: Any


def _train_epoch(
    torch: Any,
    step: _Step,
    x_train: Any,
    y_train: dict[str, Any],
    rng: np.random.Generator,
    batch_size: int,
) -> float:
    """One pass over the training frames in a seeded order, each batch half mirrored at
    random; the summed loss (per frame)."""
    step.model.train()
    frames = len(x_train)
    order = torch.from_numpy(rng.permutation(frames))
    total = 0.0
    for begin in range(0, frames, batch_size):
        index = order[begin : begin + batch_size]
        batch = x_train[index]
        flip = torch.from_numpy(rng.random(len(index)) < 0.5)
        batch[flip] = batch[flip].flip(3)
        outputs = step.model(batch)
        first, *rest = LABELS  # summed in order, as sum() would, without its int start
        loss = step.loss_function(outputs[first], y_train[first][index])
        for name in rest:
            loss = loss + step.loss_function(outputs[name], y_train[name][index])
        step.optimiser.zero_grad()
        loss.backward()
        step.optimiser.step()
        step.schedule.step()
        total += float(loss.detach()) * len(index)
    return total


def train_classifier(
    data: Path,
    out: Path,
    settings: ClassifierTrainingConfig | None = None,
    progress: IO[str] | None = sys.stderr,
) -> TrainingReport:
    """Train on ``data``'s train split, select on its val split, write ``out`` (module doc)."""
    torch = _torch()
    chosen = settings if settings is not None else ClassifierTrainingConfig()
    start = time.perf_counter()
    if chosen.threads:
        torch.set_num_threads(chosen.threads)
    torch.manual_seed(chosen.seed)
    rng = np.random.default_rng(chosen.seed)
    # 1. Data.
    train, val = load_frames(data, ("train",)), load_frames(data, ("val",))
    pixels = torch.from_numpy(train.images).float() / 255.0
    mean = pixels.mean(dim=(0, 1, 2))
    std = pixels.std(dim=(0, 1, 2)).clamp_min(1e-3)
    del pixels
    x_train, x_val = _batches(torch, train, mean, std), _batches(torch, val, mean, std)
    y_train = {name: torch.from_numpy(values) for name, values in train.labels.items()}
    # 2. Training.
    model = _network(torch)
    optimiser = torch.optim.AdamW(
        model.parameters(), lr=chosen.learning_rate, weight_decay=chosen.weight_decay
    )
    steps_per_epoch = math.ceil(len(train) / chosen.batch_size)
    schedule = torch.optim.lr_scheduler.OneCycleLR(
        optimiser,
        max_lr=chosen.learning_rate,
        total_steps=chosen.epochs * steps_per_epoch,
        pct_start=0.1,
    )
    loss_function = torch.nn.CrossEntropyLoss()
    best: tuple[float, int, dict[str, Any], dict[str, float]] = (-1.0, 0, {}, {})
    for epoch in range(1, chosen.epochs + 1):
        step = _Step(model, optimiser, schedule, loss_function)
        total = _train_epoch(torch, step, x_train, y_train, rng, chosen.batch_size)
        # 3. Validation: keep the best epoch.
        accuracy, fields = _accuracy(torch, model, x_val, val)
        if accuracy > best[0]:
            state = {key: value.clone() for key, value in model.state_dict().items()}
            best = (accuracy, epoch, state, fields)
        if progress is not None:
            progress.write(
                f"epoch {epoch}/{chosen.epochs}: loss {total / len(train):.4f}, val all-fields "
                f"{100 * accuracy:.2f} % (best {100 * best[0]:.2f} % at epoch {best[1]})\n"
            )
            progress.flush()
    # 4. Export the best epoch, checked against PyTorch.
    model.load_state_dict(best[2])
    model.eval()
    meta = {
        "format": FORMAT,
        "version": FORMAT_VERSION,
        "input_size": list(INPUT_SIZE),
        "labels": {name: list(labels) for name, labels in LABELS.items()},
        "training": {
            "data": str(data),
            "dataset": _manifest(data),
            "torch": str(torch.__version__),
            "train_frames": len(train),
            "val_frames": len(val),
            "epochs": chosen.epochs,
            "best_epoch": best[1],
            "val_all_fields_accuracy": best[0],
            "val_field_accuracy": best[3],
            "seed": chosen.seed,
        },
    }
    weights = export_weights(torch, model, mean, std, meta)
    _check_export(torch, model, weights, x_val[:32], val.images[:32])
    weights.save(out)
    return TrainingReport(
        weights=out,
        epochs=chosen.epochs,
        best_epoch=best[1],
        val_all_fields_accuracy=best[0],
        val_field_accuracy=best[3],
        train_frames=len(train),
        val_frames=len(val),
        seconds=time.perf_counter() - start,
    )


def _check_export(
    torch: Any, model: Any, weights: ClassifierWeights, inputs: Any, images: np.ndarray
) -> None:
    """NumPy's logits must be PyTorch's (to float32 round-off) on these frames."""
    with torch.no_grad():
        expected = model(inputs)
    for i, image in enumerate(images):
        logits = forward(weights, image)
        for name in LABELS:
            if not np.allclose(logits[name], expected[name][i].numpy(), atol=1e-3, rtol=1e-3):
                raise RuntimeError(f"exported weights disagree with PyTorch on {name}")
