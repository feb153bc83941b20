"""The fine-tuning run's folder: its identity, atomic checkpoints, history and resume.

``OUT/finetune.json`` names the run (checkpoint, data, settings); a folder holding another
run, or files that are not a run, is refused rather than mixed. ``OUT/best`` and ``OUT/last``
are written to a staging folder and swapped in, so a kill never leaves half a checkpoint;
``OUT/history.jsonl`` gets its lines before the checkpoint they lead to, and lines past the
checkpoint are dropped on resume.
"""

from __future__ import annotations

import enum
import json
import pickle
import shutil
from pathlib import Path
from typing import Any

from vlm_case.folders import Ownership, refusal, remove_owned
from vlm_case.validation import InvalidInputError

RUN_FILE = "finetune.json"
FORMAT = "vlm-case-finetune"


def _is_run_marker(data: bytes, directory: Path) -> bool:
    """Whether ``finetune.json`` is one this tool wrote: a JSON object naming the run."""
    del directory
    try:
        value = json.loads(data)
    except (UnicodeDecodeError, ValueError, RecursionError):
        return False
    return isinstance(value, dict) and isinstance(value.get("identity"), dict)


FINETUNE_FOLDER = Ownership(
    what="a vlm-case fine-tuning folder",
    marker=RUN_FILE,
    is_marker=_is_run_marker,
    files=frozenset({RUN_FILE, f".{RUN_FILE}.partial", "history.jsonl"}),
    folders=frozenset(
        name for kept in ("best", "last") for name in (kept, f".{kept}.partial", f".{kept}.old")
    ),
)
"""A fine-tuning folder: its ``finetune.json``, history and checkpoints, nothing else."""


class OutPlan(enum.Enum):
    """What a fine-tuning run does with its output folder."""

    NEW = "new"  # absent or empty: start there
    CONTINUE = "continue"  # the same run's folder: resume from its last checkpoint, if any
    RESTART = "restart"  # --overwrite of a fine-tuning folder: its files go, start afresh


def plan_out(out: Path, identity: dict[str, Any], overwrite: bool) -> OutPlan:
    """What the run will do with ``out``, decided before anything is loaded or written.

    Raises:
        InvalidInputError: ``out`` is a file, holds what this tool did not write, or holds
            another run and ``overwrite`` is off.
    """
    if out.exists() and not out.is_dir():
        raise InvalidInputError(f"{out}: exists and is not a folder")
    if not out.exists() or not any(out.iterdir()):
        return OutPlan.NEW
    reason = refusal(out, FINETUNE_FOLDER)
    if reason:
        raise InvalidInputError(reason)
    if overwrite:
        return OutPlan.RESTART
    stored = json.loads((out / RUN_FILE).read_bytes())
    if stored.get("identity") != identity:
        changed = sorted(
            key
            for key in set(identity) | set(stored["identity"])
            if stored["identity"].get(key) != identity.get(key)
        )
        raise InvalidInputError(
            f"{out} holds a fine-tuning run with other settings ({', '.join(changed)}); "
            "use --overwrite to start again or another --out"
        )
    return OutPlan.CONTINUE


def prepare_out(out: Path, identity: dict[str, Any], plan: OutPlan) -> bool:
    """Make ``out`` ready as :func:`plan_out` decided; True if a run there is to be resumed.
    A restart deletes only what fine-tuning wrote there, checked again first.

    Raises:
        InvalidInputError: the folder changed since it was planned for.
    """
    if plan is OutPlan.CONTINUE:
        return (out / "last" / "trainer.pt").is_file()
    if plan is OutPlan.RESTART:
        reason = refusal(out, FINETUNE_FOLDER)
        if reason or not remove_owned(out, FINETUNE_FOLDER):
            appeared = f"{out}: something else appeared in it; it is left as it is"
            raise InvalidInputError(reason or appeared)
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / RUN_FILE, {"identity": identity, "status": "running"})
    return False


def write_json(path: Path, value: dict[str, Any]) -> None:
    """``value`` as indented JSON at ``path``, written atomically."""
    partial = path.with_name(f".{path.name}.partial")
    partial.write_text(json.dumps(value, indent=2) + "\n", encoding="utf-8")
    partial.replace(path)


def replace_folder(target: Path, write: Any) -> None:
    """Write a folder through ``write(staging)`` and swap it in (never half written)."""
    staging = target.with_name(f".{target.name}.partial")
    shutil.rmtree(staging, ignore_errors=True)
    staging.mkdir(parents=True)
    write(staging)
    old = target.with_name(f".{target.name}.old")
    shutil.rmtree(old, ignore_errors=True)
    if target.exists():
        target.rename(old)
    staging.rename(target)
    shutil.rmtree(old, ignore_errors=True)


def append_history(out: Path, records: list[dict[str, Any]]) -> None:
    """Append one JSON line per step record to ``out/history.jsonl``."""
    with (out / "history.jsonl").open("a", encoding="utf-8") as stream:
        for record in records:
            stream.write(json.dumps(record) + "\n")


def save_last(
    out: Path, model: Any, optimizer: Any, step: int, best_step: int, best: float, torch: Any
) -> None:
    """Write ``out/last``: the adapter, the optimizer state and where the run stands."""

    def write(folder: Path) -> None:
        model.save_pretrained(folder)
        state = {
            "step": step,
            "best_step": best_step,
            "best": best,
            "optimizer": optimizer.state_dict(),
        }
        torch.save(state, folder / "trainer.pt")

    replace_folder(out / "last", write)


def load_last(out: Path, model: Any, optimizer: Any, torch: Any) -> tuple[int, int, float]:
    """Restore ``out/last`` into the adapter and optimizer; the step, best step and best
    accuracy it was taken at (InvalidInputError if it cannot be read)."""
    from peft import set_peft_model_state_dict
    from safetensors.torch import load_file

    folder = out / "last"
    try:
        state = torch.load(folder / "trainer.pt", map_location="cpu", weights_only=True)
        weights = load_file(str(folder / "adapter_model.safetensors"))
        step, best_step, best = int(state["step"]), int(state["best_step"]), float(state["best"])
        optimizer_state = state["optimizer"]
    except (
        OSError,
        RuntimeError,
        ValueError,
        KeyError,
        TypeError,
        pickle.UnpicklingError,
    ) as error:
        raise InvalidInputError(
            f"{folder}: cannot resume from it ({error}); use --overwrite"
        ) from None
    set_peft_model_state_dict(model, weights)
    optimizer.load_state_dict(optimizer_state)
    # Lines after the checkpoint belong to steps that will be run again.
    history = out / "history.jsonl"
    if history.exists():
        kept = [
            line
            for line in history.read_text(encoding="utf-8").splitlines()
            if line.strip() and json.loads(line)["step"] <= step
        ]
        history.write_text("".join(f"{line}\n" for line in kept), encoding="utf-8")
    return step, best_step, best
