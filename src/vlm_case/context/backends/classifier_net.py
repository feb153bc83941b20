"""The embedded classifier's network, evaluated with NumPy alone (no PyTorch, no GPU).

A small convolutional network reads a frame resized to 160 x 90 and answers the four
context fields:

    4 x [3x3 convolution, stride 2, padding 1, ReLU]   3 -> 16 -> 32 -> 64 -> 64 channels
    average pooling to a 3 x 4 grid                    64 x 12 = 768 features
    fully connected 768 -> 64, ReLU
    one linear head per field                          3 + 3 + 2 + 3 logits

Batch normalisation, used in training, is folded into the convolutions when the weights
are exported. The weights travel as a NumPy ``.npz`` archive (loaded with
``allow_pickle=False``: no code can come with them) holding every array below and a JSON
``meta`` string (format version, input size, normalisation, label order, training record).
"""

from __future__ import annotations

import itertools
import json
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vlm_case.context.labels import FIELD_TYPES

FloatArray = NDArray[np.float32]

FORMAT = "vlm-case context classifier"
FORMAT_VERSION = 1
INPUT_SIZE = (160, 90)
"""(width, height) of the network's input."""

CHANNELS = (3, 16, 32, 64, 64)
GRID = (3, 4)
"""(rows, columns) of the pooled feature grid."""
HIDDEN = 64
LABELS: dict[str, tuple[str, ...]] = {
    name: tuple(str(label) for label in kind) for name, kind in FIELD_TYPES.items()
}
"""Each head's labels, in the order of its logits."""


def expected_shapes() -> dict[str, tuple[int, ...]]:
    """The name and shape of every array a weights file must hold."""
    shapes: dict[str, tuple[int, ...]] = {}
    for i, (c_in, c_out) in enumerate(itertools.pairwise(CHANNELS)):
        shapes[f"conv{i}.weight"] = (c_out, c_in, 3, 3)
        shapes[f"conv{i}.bias"] = (c_out,)
    features = CHANNELS[-1] * GRID[0] * GRID[1]
    shapes["hidden.weight"] = (HIDDEN, features)
    shapes["hidden.bias"] = (HIDDEN,)
    for name, labels in LABELS.items():
        shapes[f"head.{name}.weight"] = (len(labels), HIDDEN)
        shapes[f"head.{name}.bias"] = (len(labels),)
    shapes["input.mean"] = (3,)
    shapes["input.std"] = (3,)
    return shapes


class WeightsError(ValueError):
    """A weights file is missing, truncated, of another format or of the wrong shape."""


META_MAX_CHARS = 1 << 16
"""The longest metadata record read (the saved one is about 1 kB)."""


def _checked_members(archive: zipfile.ZipFile) -> dict[str, np.ndarray]:
    """The arrays of a weights archive, each checked against what the network needs before
    any of it is read: no member but the expected ones, each a ``.npy`` whose header declares
    the expected shape and a float dtype (the metadata: one string of bounded length), so a
    member that declares terabytes, holds strings or objects, or was added is never loaded."""
    shapes = expected_shapes()
    members = {info.filename: info for info in archive.infolist()}
    unexpected = sorted(set(members) - {f"{name}.npy" for name in [*shapes, "meta"]})
    if unexpected:
        raise WeightsError(f"holds members the network has no use for: {', '.join(unexpected)}")
    raw: dict[str, np.ndarray] = {}
    for member in members:
        name = member.removesuffix(".npy")
        with archive.open(member) as stream:
            version = np.lib.format.read_magic(stream)
            if version == (1, 0):
                shape, fortran, dtype = np.lib.format.read_array_header_1_0(stream)
            elif version == (2, 0):
                shape, fortran, dtype = np.lib.format.read_array_header_2_0(stream)
            else:
                raise WeightsError(f"{name}: .npy format version {version} is not read")
            if name == "meta":
                if shape != () or dtype.kind != "U" or dtype.itemsize > 4 * META_MAX_CHARS:
                    raise WeightsError("meta: expected one string of at most 64 k characters")
            elif shape != shapes[name]:
                raise WeightsError(f"{name} has shape {shape}, expected {shapes[name]}")
            elif dtype.kind != "f" or dtype.itemsize not in (4, 8):
                raise WeightsError(f"{name} is of dtype {dtype}, expected float32")
            count = int(np.prod(shape))
            data = stream.read(count * dtype.itemsize)
            if len(data) != count * dtype.itemsize:
                raise WeightsError(f"{name}: truncated")
            flat = np.frombuffer(data, dtype=dtype)
            raw[name] = flat.reshape(shape, order="F") if fortran else flat.reshape(shape)
    return raw


@dataclass(frozen=True)
class ClassifierWeights:
    """Validated weights and their metadata."""

    arrays: dict[str, FloatArray]
    meta: dict[str, Any]

    @classmethod
    def load(cls, path: Path) -> ClassifierWeights:
        """Read and check a weights file.

        Raises:
            WeightsError: naming the file and what is wrong with it.
        """
        try:
            with zipfile.ZipFile(Path(path)) as archive:
                raw = _checked_members(archive)
        except FileNotFoundError:
            raise WeightsError(f"{path}: no such weights file") from None
        except WeightsError as error:
            raise WeightsError(f"{path}: {error}") from None
        except (OSError, ValueError, EOFError, zipfile.BadZipFile) as error:
            raise WeightsError(f"{path}: not a readable .npz weights file ({error})") from None
        return cls.from_arrays(raw, str(path))

    @classmethod
    def from_arrays(cls, raw: dict[str, np.ndarray], source: str) -> ClassifierWeights:
        """Check arrays (as a file holds them) against the architecture."""
        if "meta" not in raw:
            raise WeightsError(f"{source}: no meta record")
        try:
            meta = json.loads(str(raw["meta"]))
        except json.JSONDecodeError as error:
            raise WeightsError(f"{source}: meta is not JSON ({error.msg})") from None
        except RecursionError:
            raise WeightsError(f"{source}: meta is nested too deeply to be a record") from None
        if not isinstance(meta, dict) or meta.get("format") != FORMAT:
            raise WeightsError(f"{source}: not a {FORMAT} file")
        if meta.get("version") != FORMAT_VERSION:
            raise WeightsError(
                f"{source}: format version {meta.get('version')!r}, this vlm-case reads "
                f"{FORMAT_VERSION}"
            )
        if meta.get("labels") != {name: list(labels) for name, labels in LABELS.items()}:
            raise WeightsError(f"{source}: its label order is not this vlm-case's")
        arrays: dict[str, FloatArray] = {}
        for name, shape in expected_shapes().items():
            if name not in raw:
                raise WeightsError(f"{source}: missing array {name}")
            array = raw[name]
            if array.shape != shape:
                raise WeightsError(f"{source}: {name} has shape {array.shape}, expected {shape}")
            if not np.isfinite(array).all():
                raise WeightsError(f"{source}: {name} holds NaN or inf")
            arrays[name] = np.ascontiguousarray(array, dtype=np.float32)
        return cls(arrays, meta)

    def save(self, path: Path) -> Path:
        """Write the weights (atomically: a reader never sees half a file)."""
        path.parent.mkdir(parents=True, exist_ok=True)
        partial = path.with_name(f".{path.name}.partial")
        contents: dict[str, Any] = {"meta": np.array(json.dumps(self.meta)), **self.arrays}
        with partial.open("wb") as stream:
            np.savez_compressed(stream, **contents)
        partial.replace(path)
        return path


def _conv_stride2(x: FloatArray, weight: FloatArray, bias: FloatArray) -> FloatArray:
    """3x3 convolution, stride 2, zero padding 1, then ReLU; ``x`` is (C, H, W)."""
    channels, height, width = x.shape
    padded = np.pad(x, ((0, 0), (1, 1), (1, 1)))
    out_h, out_w = (height + 1) // 2, (width + 1) // 2
    s_c, s_h, s_w = padded.strides
    patches = np.lib.stride_tricks.as_strided(
        padded,
        shape=(channels, 3, 3, out_h, out_w),
        strides=(s_c, s_h, s_w, 2 * s_h, 2 * s_w),
        writeable=False,
    )
    columns = patches.reshape(channels * 9, out_h * out_w)
    # einsum, not matmul: a multi-threaded BLAS would spin threads on every frame beside the
    # control loop (measured: +12-14 % wall time per run on two cores, +1-5 % with einsum).
    out = np.einsum("ok,kn->on", weight.reshape(weight.shape[0], -1), columns) + bias[:, None]
    return np.asarray(np.maximum(out, 0.0).reshape(weight.shape[0], out_h, out_w))


def _grid_pool(x: FloatArray) -> FloatArray:
    """Average pooling to a GRID of cells (cell edges as PyTorch's adaptive pooling)."""
    channels, height, width = x.shape
    rows, cols = GRID
    out = np.empty((channels, rows, cols), dtype=np.float32)
    for r in range(rows):
        top, bottom = (r * height) // rows, -((-(r + 1) * height) // rows)
        for c in range(cols):
            left, right = (c * width) // cols, -((-(c + 1) * width) // cols)
            out[:, r, c] = x[:, top:bottom, left:right].mean(axis=(1, 2))
    return out


def forward(weights: ClassifierWeights, image: NDArray[np.uint8]) -> dict[str, FloatArray]:
    """Logits per field for one input-size frame (H x W x 3, uint8)."""
    a = weights.arrays
    x = image.astype(np.float32).transpose(2, 0, 1) / 255.0
    x = ((x - a["input.mean"][:, None, None]) / a["input.std"][:, None, None]).astype(
        np.float32, copy=False
    )
    for i in range(len(CHANNELS) - 1):
        x = _conv_stride2(x, a[f"conv{i}.weight"], a[f"conv{i}.bias"])
    features = _grid_pool(x).reshape(-1)
    hidden = np.maximum(np.einsum("ok,k->o", a["hidden.weight"], features) + a["hidden.bias"], 0)
    return {
        name: np.einsum("ok,k->o", a[f"head.{name}.weight"], hidden) + a[f"head.{name}.bias"]
        for name in LABELS
    }


def softmax(logits: FloatArray) -> FloatArray:
    """Probabilities of one head's logits."""
    shifted = np.exp(logits - logits.max())
    return np.asarray(shifted / shifted.sum(), dtype=np.float32)


def prepare_input(image: NDArray[np.uint8]) -> NDArray[np.uint8]:
    """A frame of any size as the network's input: resized to INPUT_SIZE (PIL, bilinear).

    Training and inference both go through this one function, so they see the same pixels.
    """
    if image.shape[1::-1] == INPUT_SIZE:
        return image
    from PIL import Image

    resized = Image.fromarray(image).resize(INPUT_SIZE, Image.Resampling.BILINEAR)
    return np.asarray(resized, dtype=np.uint8)
