"""Loading a Qwen3-VL checkpoint (and a LoRA adapter) and turning a frame into its inputs.

The model comes from ``transformers``; the inputs are built here from the checkpoint's own
tokenizer, chat template and image-processor settings rather than through ``AutoProcessor``:
in transformers 5 the Qwen3-VL processor also needs a video processor, which needs
torchvision, and torchvision from PyPI drags in a CUDA build of torch. What the processor
would do for one image is three steps, done here the same way:

1. the chat template renders the prompt with one image placeholder;
2. the image processor turns the (resized) frame into patches and its grid (t, h, w);
3. the placeholder is repeated once per merged patch (h * w / merge^2), and the token types
   mark the image tokens for the model's multimodal rotary positions.

Everything here imports torch lazily; it is used by the ``transformers`` backend and by
``vlm-case vlm finetune``.
"""

from __future__ import annotations

import functools
import json
import math
import pickle
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from vlm_case.context.backends.base import BackendError

IMAGE_TOKEN = "<|image_pad|>"
"""Qwen's image placeholder, repeated once per merged patch."""

SUPPORTED_MODEL_TYPES = ("qwen3_vl", "qwen3_vl_moe")


def _torch() -> Any:
    """PyTorch, after checking that the VLM libraries are all there."""
    try:
        import torch
        import transformers  # noqa: F401
    except ImportError:
        raise BackendError(
            "the transformers backend needs PyTorch, transformers and peft: "
            "pip install 'vlm-case[vlm]'"
        ) from None
    return torch


def resolve_device(device: str) -> str:
    """``auto`` as the first CUDA GPU if there is one, else the CPU."""
    torch = _torch()
    if device == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    if device.startswith("cuda") and not torch.cuda.is_available():
        raise BackendError(f"device {device!r}: no CUDA GPU is visible to PyTorch")
    return device


def resolve_dtype(dtype: str, device: str) -> Any:
    """The torch dtype: ``auto`` is bfloat16 on a GPU that supports it, float32 elsewhere."""
    torch = _torch()
    if dtype == "auto":
        on_gpu = device.startswith("cuda")
        return torch.bfloat16 if on_gpu and torch.cuda.is_bf16_supported() else torch.float32
    return getattr(torch, dtype)


def fit_image_size(width: int, height: int, max_pixels: int, factor: int) -> tuple[int, int]:
    """The largest (width, height), sides multiples of ``factor``, within ``max_pixels``.

    The aspect ratio is kept as closely as the multiples allow; a side is never below
    ``factor`` (so a very elongated frame loses from its long side).
    """
    scale = min(1.0, math.sqrt(max_pixels / (width * height)))
    fitted_w = max(factor, int(width * scale) // factor * factor)
    fitted_h = max(factor, int(height * scale) // factor * factor)
    while fitted_w * fitted_h > max_pixels and max(fitted_w, fitted_h) > factor:
        if fitted_w >= fitted_h:
            fitted_w -= factor
        else:
            fitted_h -= factor
    return fitted_w, fitted_h


@dataclass
class VlmProcessor:
    """The checkpoint's tokenizer and image processor, and how a frame becomes inputs.

    Attributes:
        tokenizer: the checkpoint's tokenizer (with its chat template).
        image_processor: the checkpoint's image processor (patches and grid).
        max_pixels: frames are scaled down to at most this many pixels first.
    """

    tokenizer: Any
    image_processor: Any
    max_pixels: int

    @property
    def factor(self) -> int:
        """Image sides are multiples of this (the patch size times the merge size)."""
        return int(self.image_processor.patch_size) * int(self.image_processor.merge_size)

    @property
    def end_of_turn_id(self) -> int:
        """The token that ends the assistant's turn (Qwen's ``<|im_end|>``)."""
        token_id = self.tokenizer.convert_tokens_to_ids("<|im_end|>")
        if isinstance(token_id, int) and token_id != self.tokenizer.unk_token_id:
            return token_id
        return int(self.tokenizer.eos_token_id)

    def prompt_text(self, prompt: str) -> str:
        """The chat-template text of one user turn (image, then prompt), ready for the answer."""
        messages = [
            {"role": "user", "content": [{"type": "image"}, {"type": "text", "text": prompt}]}
        ]
        text = self.tokenizer.apply_chat_template(
            messages, add_generation_prompt=True, tokenize=False
        )
        if text.count(IMAGE_TOKEN) != 1:
            raise BackendError(
                f"the checkpoint's chat template renders {text.count(IMAGE_TOKEN)} "
                f"{IMAGE_TOKEN} placeholders for one image; expected 1 (not a Qwen3-VL template?)"
            )
        return str(text)

    def encode(self, image: np.ndarray, prompt: str) -> dict[str, Any]:
        """The model inputs for one frame and the prompt (a batch of one, on the CPU)."""
        from PIL import Image

        torch = _torch()
        height, width = image.shape[:2]
        size = fit_image_size(width, height, self.max_pixels, self.factor)
        picture = Image.fromarray(image, mode="RGB")
        if size != (width, height):
            picture = picture.resize(size, Image.Resampling.BICUBIC)
        pixels = self.image_processor(images=[picture], return_tensors="pt")
        grid = pixels["image_grid_thw"]
        count = int(grid[0].prod()) // int(self.image_processor.merge_size) ** 2
        text = self.prompt_text(prompt).replace(IMAGE_TOKEN, IMAGE_TOKEN * count)
        ids = self.tokenizer(text, add_special_tokens=False, return_tensors="pt")["input_ids"]
        image_id = self.tokenizer.convert_tokens_to_ids(IMAGE_TOKEN)
        if int((ids == image_id).sum()) != count:
            raise BackendError(f"the tokenizer does not keep {IMAGE_TOKEN} as one token")
        return {
            "input_ids": ids,
            "attention_mask": torch.ones_like(ids),
            "mm_token_type_ids": (ids == image_id).long(),
            "pixel_values": pixels["pixel_values"],
            "image_grid_thw": grid,
        }

    def answer_ids(self, text: str) -> list[int]:
        """The tokens of (part of) an answer, as they follow the prompt."""
        return list(self.tokenizer(text, add_special_tokens=False)["input_ids"])


CODE_CONFIG_FILES = (
    "config.json",
    "tokenizer_config.json",
    "preprocessor_config.json",
    "processor_config.json",
    "video_preprocessor_config.json",
    "adapter_config.json",
)
"""The files of a checkpoint or adapter folder whose ``auto_map`` would name code to run."""
CONFIG_MAX_BYTES = 4 << 20
"""A configuration file larger than this is not read (a checkpoint's are a few kB)."""


def refuse_remote_code(location: str | Path) -> None:
    """Refuse a local checkpoint or adapter folder that asks to run code of its own.

    A configuration with an ``auto_map`` names Python (in the folder or elsewhere) that
    ``transformers`` would import if allowed; vlm-case never allows it (every
    ``from_pretrained`` is called with ``trust_remote_code=False``, so no prompt offers it
    either), and says so here in one line instead. A hub id is left to that flag.

    Raises:
        BackendError: the folder asks for code of its own, or a configuration file in it
            cannot be read as JSON.
    """
    folder = Path(location)
    if not folder.is_dir():
        return
    for name in CODE_CONFIG_FILES:
        path = folder / name
        if not path.is_file():
            continue
        if path.stat().st_size > CONFIG_MAX_BYTES:
            raise BackendError(f"{path}: larger than {CONFIG_MAX_BYTES >> 20} MiB, not a config")
        try:
            value = json.loads(path.read_bytes())
        except (UnicodeDecodeError, ValueError, RecursionError) as error:
            raise BackendError(f"{path}: not a JSON configuration ({error})") from None
        if isinstance(value, dict) and "auto_map" in value:
            raise BackendError(
                f"{path}: asks to run code of its own (auto_map); vlm-case never runs code "
                "from a model folder"
            )


PICKLED_WEIGHTS = (".bin", ".pt", ".pth", ".pkl", ".ckpt")
"""Suffixes of weight files in Python's pickle format, which can run code when loaded."""


def refuse_pickled_weights(location: str | Path) -> None:
    """Refuse a local checkpoint or adapter folder whose weights are pickled only.

    Weights are loaded from safetensors files alone (``use_safetensors=True``, and an
    adapter must hold ``adapter_model.safetensors``): a pickle can carry code, and a
    restricted unpickler's refusals would surface as tracebacks, so such a folder is refused
    in one line before anything is opened. A hub id is left to ``use_safetensors``.

    Raises:
        BackendError: the folder holds pickled weights and no safetensors file.
    """
    folder = Path(location)
    if not folder.is_dir():
        return
    files = [entry for entry in folder.iterdir() if entry.is_file()]
    if any(entry.suffix == ".safetensors" for entry in files):
        return
    pickled = sorted(entry.name for entry in files if entry.suffix in PICKLED_WEIGHTS)
    if pickled:
        raise BackendError(
            f"{folder}: holds pickled weights only ({', '.join(pickled[:3])}); vlm-case loads "
            "safetensors only (a pickle can run code): convert them first"
        )


def load_processor(model: str, max_pixels: int, local_files_only: bool = False) -> VlmProcessor:
    """The tokenizer and image processor of a checkpoint (folder or hub id); never code of
    the checkpoint's own (:func:`refuse_remote_code`)."""
    _torch()  # names the extra if transformers is missing
    from transformers import AutoImageProcessor, AutoTokenizer

    refuse_remote_code(model)
    try:
        tokenizer = AutoTokenizer.from_pretrained(
            model, local_files_only=local_files_only, trust_remote_code=False
        )
        image_processor = AutoImageProcessor.from_pretrained(
            model, local_files_only=local_files_only, trust_remote_code=False
        )
    except (OSError, ValueError) as error:
        raise BackendError(
            f"cannot load the tokenizer or image processor of {model!r}: {error}"
        ) from None
    if not getattr(tokenizer, "chat_template", None):
        raise BackendError(f"{model!r} has no chat template")
    return VlmProcessor(tokenizer, image_processor, max_pixels)


def check_adapter(adapter: str | Path) -> Path:
    """``adapter`` as a folder holding a PEFT adapter, or a BackendError saying what is wrong."""
    path = Path(adapter)
    if not path.is_dir():
        raise BackendError(f"adapter {str(path)!r}: no such folder")
    if not (path / "adapter_config.json").is_file():
        raise BackendError(f"adapter {str(path)!r}: no adapter_config.json (not a PEFT adapter)")
    if not (path / "adapter_model.safetensors").is_file():
        refuse_pickled_weights(path)
        raise BackendError(f"adapter {str(path)!r}: no adapter_model.safetensors")
    return path


def load_model(
    model: str,
    adapter: str | None = None,
    device: str = "auto",
    dtype: str = "auto",
    local_files_only: bool = False,
    quantization: Any = None,
) -> Any:
    """A Qwen3-VL checkpoint in eval mode on ``device``, with a LoRA adapter if given.

    ``quantization`` is a ``transformers`` quantization config (4-bit QLoRA training), in
    which case the weights are placed on the device as they load.

    Raises:
        BackendError: the libraries are missing, the checkpoint cannot be loaded or is not a
            Qwen3-VL model, or the adapter folder is missing or not a PEFT adapter.
    """
    _torch()  # names the extra if transformers is missing
    from transformers import AutoConfig, AutoModelForImageTextToText

    refuse_remote_code(model)
    refuse_pickled_weights(model)
    adapter_path = check_adapter(adapter) if adapter is not None else None
    if adapter_path is not None:
        refuse_remote_code(adapter_path)
    where = resolve_device(device)
    try:
        config = AutoConfig.from_pretrained(
            model, local_files_only=local_files_only, trust_remote_code=False
        )
    except (OSError, ValueError) as error:
        raise BackendError(f"cannot load the configuration of {model!r}: {error}") from None
    if config.model_type not in SUPPORTED_MODEL_TYPES:
        raise BackendError(
            f"{model!r} is a {config.model_type!r} model; the backend reads Qwen3-VL "
            f"({', '.join(SUPPORTED_MODEL_TYPES)})"
        )
    options: dict[str, Any] = {}
    if quantization is not None:
        options = {"quantization_config": quantization, "device_map": {"": where}}
    try:
        network = AutoModelForImageTextToText.from_pretrained(
            model,
            dtype=resolve_dtype(dtype, where),
            local_files_only=local_files_only,
            trust_remote_code=False,
            use_safetensors=True,
            **options,
        )
    except (OSError, ValueError, ImportError, pickle.UnpicklingError) as error:
        raise BackendError(f"cannot load the weights of {model!r}: {error}") from None
    if adapter_path is not None:
        try:
            from peft import PeftModel
        except ImportError:
            raise BackendError("a LoRA adapter needs peft: pip install 'vlm-case[vlm]'") from None
        try:
            network = PeftModel.from_pretrained(network, str(adapter_path))
        except (OSError, ValueError, RuntimeError, pickle.UnpicklingError) as error:
            raise BackendError(f"cannot apply the adapter {str(adapter_path)!r}: {error}") from None
    if quantization is None:
        network.to(where)
    network.eval()
    return network


def _stamp(location: str | None) -> tuple[tuple[str, int, int], ...]:
    """What identifies a local folder's current files (names, sizes, times); () for a hub id."""
    if location is None or not Path(location).is_dir():
        return ()
    return tuple(
        sorted(
            (entry.name, entry.stat().st_size, entry.stat().st_mtime_ns)
            for entry in Path(location).iterdir()
            if entry.is_file()
        )
    )


@functools.lru_cache(maxsize=2)
def _cached_model(
    model: str,
    adapter: str | None,
    device: str,
    dtype: str,
    local_files_only: bool,
    stamps: tuple[object, ...],
) -> tuple[Any, threading.Lock]:
    del stamps  # part of the key only: rewritten files load afresh
    return load_model(model, adapter, device, dtype, local_files_only), threading.Lock()


def shared_model(
    model: str,
    adapter: str | None,
    device: str,
    dtype: str,
    local_files_only: bool,
) -> tuple[Any, threading.Lock]:
    """:func:`load_model` once per process for the same arguments and files, with the lock
    that serialises readings on it.

    A sweep composes one run after another in each worker, and every run builds its backend
    anew; reloading an 8B checkpoint for each would cost more than the run. The two most
    recent models stay loaded; a local checkpoint or adapter whose files changed is loaded
    again.
    """
    stamps = (_stamp(model), _stamp(adapter))
    return _cached_model(model, adapter, device, dtype, local_files_only, stamps)
