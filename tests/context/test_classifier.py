"""The embedded classifier: its weights file is checked, its input is checked, NumPy is PyTorch."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from vlm_case.context.backends import BackendError, ContextRequest
from vlm_case.context.backends.classifier import FRAME_SIZE, ClassifierBackend
from vlm_case.context.backends.classifier_net import (
    FORMAT,
    FORMAT_VERSION,
    INPUT_SIZE,
    LABELS,
    ClassifierWeights,
    expected_shapes,
    forward,
)
from vlm_case.scenarios.paper import get_condition


def random_weights(seed: int = 0) -> ClassifierWeights:
    """Untrained weights of the right shapes (what the file checks are about)."""
    rng = np.random.default_rng(seed)
    arrays = {
        name: rng.normal(0.0, 0.2, shape).astype(np.float32)
        for name, shape in expected_shapes().items()
    }
    arrays["input.std"] = np.ones(3, np.float32)
    meta = {
        "format": FORMAT,
        "version": FORMAT_VERSION,
        "input_size": list(INPUT_SIZE),
        "labels": {name: list(labels) for name, labels in LABELS.items()},
    }
    return ClassifierWeights.from_arrays({"meta": np.array(json.dumps(meta)), **arrays}, "test")


@pytest.fixture
def weights_file(tmp_path: Path) -> Path:
    return random_weights().save(tmp_path / "weights.npz")


def test_saved_weights_load_back_and_answer_every_field(weights_file: Path) -> None:
    backend = ClassifierBackend.load(weights_file)
    image = np.random.default_rng(1).integers(0, 255, (180, 320, 3), dtype=np.uint8)
    answer = backend.infer(ContextRequest(7, 0.0, image, truth=get_condition("N1").context))
    assert answer.frame_id == 7
    assert answer.context is not None
    assert set(answer.confidence) == set(LABELS)
    assert all(0.0 < value <= 1.0 for value in answer.confidence.values())


def _damage_truncate(path: Path) -> None:
    path.write_bytes(path.read_bytes()[:200])


def _damage_shape(path: Path) -> None:
    with np.load(path) as archive:
        arrays = {name: archive[name] for name in archive.files}
    arrays["conv1.weight"] = arrays["conv1.weight"][:, :8]
    np.savez(path, **arrays)


def _damage_version(path: Path) -> None:
    with np.load(path) as archive:
        arrays = {name: archive[name] for name in archive.files}
    meta = json.loads(str(arrays["meta"]))
    arrays["meta"] = np.array(json.dumps({**meta, "version": 99}))
    np.savez(path, **arrays)


def _damage_nan(path: Path) -> None:
    with np.load(path) as archive:
        arrays = {name: archive[name] for name in archive.files}
    arrays["hidden.bias"][3] = np.nan
    np.savez(path, **arrays)


def _damage_pickle(path: Path) -> None:
    np.save(path.with_suffix(".npy"), np.array([{"a": 1}], dtype=object), allow_pickle=True)
    path.with_suffix(".npy").replace(path)


@pytest.mark.parametrize(
    ("damage", "message"),
    [
        (lambda p: p.unlink(), "no such weights file"),
        (_damage_truncate, "not a readable .npz weights file"),
        (_damage_shape, r"conv1.weight has shape \(32, 8, 3, 3\), expected \(32, 16, 3, 3\)"),
        (_damage_version, "format version 99"),
        (_damage_nan, "hidden.bias holds NaN"),
        (_damage_pickle, "not a readable .npz weights file"),
    ],
)
def test_a_bad_weights_file_is_a_clear_error(
    weights_file: Path, damage: object, message: str
) -> None:
    damage(weights_file)  # type: ignore[operator]
    with pytest.raises(BackendError, match=message):
        ClassifierBackend.load(weights_file)


@pytest.mark.parametrize(
    ("image", "message"),
    [
        (np.zeros((90, 160, 3), np.uint8), "expected shape (180, 320, 3)"),
        (np.zeros((180, 320, 3), np.float32), "expected dtype uint8"),
        (np.zeros((180, 320), np.uint8), "expected shape (180, 320, 3)"),
        ("a picture", "expected a NumPy array"),
        (None, "expected a NumPy array"),
    ],
)
def test_a_frame_of_the_wrong_size_or_type_is_refused(
    weights_file: Path, image: object, message: str
) -> None:
    backend = ClassifierBackend.load(weights_file)
    answer = backend.infer(ContextRequest(0, 0.0, image, get_condition("N1").context))  # type: ignore[arg-type]
    assert answer.context is None
    assert message in answer.error


def test_numpy_gives_pytorchs_logits() -> None:
    torch = pytest.importorskip("torch")
    from vlm_case.perception.train import _network, export_weights

    torch.manual_seed(3)
    model = _network(torch)
    # Non-trivial batch-norm statistics, so that folding them is tested too.
    model.train()
    with torch.no_grad():
        for _ in range(3):
            model(torch.randn(8, 3, INPUT_SIZE[1], INPUT_SIZE[0]))
    model.eval()
    mean, std = torch.tensor([0.4, 0.5, 0.6]), torch.tensor([0.2, 0.25, 0.3])
    meta = {
        "format": FORMAT,
        "version": FORMAT_VERSION,
        "input_size": list(INPUT_SIZE),
        "labels": {name: list(labels) for name, labels in LABELS.items()},
    }
    weights = export_weights(torch, model, mean, std, meta)
    images = np.random.default_rng(0).integers(0, 255, (4, 90, 160, 3), dtype=np.uint8)
    x = torch.from_numpy(images).permute(0, 3, 1, 2).float() / 255.0
    x = (x - mean[None, :, None, None]) / std[None, :, None, None]
    with torch.no_grad():
        expected = model(x)
    for i, image in enumerate(images):
        logits = forward(weights, image)
        for name in LABELS:
            np.testing.assert_allclose(logits[name], expected[name][i].numpy(), atol=2e-4)


def test_the_frame_size_it_asks_for_is_twice_its_input() -> None:
    assert (2 * INPUT_SIZE[0], 2 * INPUT_SIZE[1]) == FRAME_SIZE


# Weights files built to exhaust memory or to be something other than weights.


def _with_member(path: Path, name: str, write: object) -> None:
    """Rewrite the archive with member ``name`` replaced (or added) by what ``write`` puts in
    an open member stream; every other member copied as it is."""
    import zipfile

    with zipfile.ZipFile(path) as source:
        kept = {info.filename: source.read(info) for info in source.infolist()}
    kept.pop(name, None)
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as target:
        for member, data in kept.items():
            target.writestr(member, data)
        with target.open(name, "w", force_zip64=True) as stream:
            write(stream)  # type: ignore[operator]


def _npy_header(stream: object, shape: tuple[int, ...], descr: str = "<f4") -> None:
    header = {"descr": descr, "fortran_order": False, "shape": shape}
    np.lib.format.write_array_header_2_0(stream, header)  # type: ignore[arg-type]


def _huge_extra_member(stream: object) -> None:
    zeros = bytes(1 << 20)
    for _ in range(256):  # 256 MiB of zeros: under 1 MiB compressed
        stream.write(zeros)  # type: ignore[attr-defined]


def _declares_terabytes(stream: object) -> None:
    _npy_header(stream, (1 << 40, 2))  # 8 TiB of float32 declared, nothing behind it


def _strings(stream: object) -> None:
    np.save(stream, np.full(expected_shapes()["conv0.weight"], "abcd"))  # type: ignore[arg-type]


def _truncated(stream: object) -> None:
    _npy_header(stream, expected_shapes()["hidden.weight"])
    stream.write(bytes(100))  # type: ignore[attr-defined]


def _deep_meta(stream: object) -> None:
    np.save(stream, np.array("[" * 60_000))  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("member", "write", "message"),
    [
        ("extra.npy", _huge_extra_member, "members the network has no use for: extra.npy"),
        ("hidden.weight.npy", _declares_terabytes, r"hidden.weight has shape \(1099511627776, 2\)"),
        ("conv0.weight.npy", _strings, "conv0.weight is of dtype <U4, expected float32"),
        ("hidden.weight.npy", _truncated, "hidden.weight: truncated"),
        ("meta.npy", _deep_meta, "meta is nested too deeply"),
    ],
    ids=["extra-256MiB", "declares-8TiB", "strings", "truncated", "deep-meta"],
)
def test_a_weights_bomb_is_refused_before_any_array_is_loaded(
    weights_file: Path, member: str, write: object, message: str
) -> None:
    import tracemalloc

    _with_member(weights_file, member, write)
    assert weights_file.stat().st_size < 8 << 20
    tracemalloc.start()
    try:
        with pytest.raises(BackendError, match=message):
            ClassifierBackend.load(weights_file)
        _, peak_bytes = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak_bytes < 32 << 20
