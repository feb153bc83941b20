"""The fine-tuning run's folder: its identity, atomic checkpoints, history and resume.

``OUT/finetune.json`` names the run (checkpoint, data, settings); a folder holding another
run, or files that are not a run, is refused rather than mixed. ``OUT/best`` and ``OUT/last``
are written to a staging folder and swapped in, so a kill never leaves half a checkpoint;
``OUT/history.jsonl`` gets its lines before the checkpoint they lead to, and lines past the
checkpoint are dropped on resume.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

from vlm_case.validation import InvalidInputError

RUN_FILE = "finetune.json"
FORMAT = "vlm-case-finetune"


def prepare_out(out: Path, identity: dict[str, Any], overwrite: bool) -> bool:
    """Make ``out`` ready; True if a run there is to be resumed."""
    run_file = out / RUN_FILE
    if out.exists() and overwrite:
        if any(out.iterdir()) and not run_file.is_file():
            raise InvalidInputError(f"{out}: not a fine-tuning folder; refusing to delete it")
        shutil.rmtree(out)
    if out.exists() and any(out.iterdir()):
        try:
            stored = json.loads(run_file.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            raise InvalidInputError(
                f"{out}: not empty and not a fine-tuning folder; choose another --out"
            ) from None
        if stored.get("identity") != identity:
            changed = sorted(
                key
                for key in set(identity) | set(stored.get("identity", {}))
                if stored.get("identity", {}).get(key) != identity.get(key)
            )
            raise InvalidInputError(
                f"{out} holds a fine-tuning run with other settings ({', '.join(changed)}); "
                "use --overwrite to start again or another --out"
            )
        return (out / "last" / "trainer.pt").is_file()
    out.mkdir(parents=True, exist_ok=True)
    write_json(run_file, {"identity": identity, "status": "running"})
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
    except (OSError, RuntimeError, ValueError) as error:
        raise InvalidInputError(
            f"{folder}: cannot resume from it ({error}); use --overwrite"
        ) from None
    set_peft_model_state_dict(model, weights)
    optimizer.load_state_dict(state["optimizer"])
    # Lines after the checkpoint belong to steps that will be run again.
    history = out / "history.jsonl"
    if history.exists():
        kept = [
            line
            for line in history.read_text(encoding="utf-8").splitlines()
            if line.strip() and json.loads(line)["step"] <= state["step"]
        ]
        history.write_text("".join(f"{line}\n" for line in kept), encoding="utf-8")
    return int(state["step"]), int(state["best_step"]), float(state["best"])
