"""The transformers backend on a tiny offline Qwen3-VL: valid answers, exact label scores."""

from __future__ import annotations

import json
import shutil
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from vlm_case.config import VlmCaseConfig
from vlm_case.context.answer import FIELD_NAMES, answer_text, answer_through, field_labels
from vlm_case.context.backends.base import BackendError, ContextRequest, validate_answer
from vlm_case.context.backends.config import Decoding, TransformersConfig
from vlm_case.context.backends.vlm_model import fit_image_size
from vlm_case.context.config import ContextConfig
from vlm_case.context.labels import ALL_CONTEXTS
from vlm_case.context.parser import parse_context
from vlm_case.validation import ConfigError

SIZE = (160, 90)


def _settings(model: Path, **changes: object) -> TransformersConfig:
    base = TransformersConfig(model=str(model), device="cpu", image_size=SIZE, max_pixels=160 * 96)
    return replace(base, **changes)  # type: ignore[arg-type]


def _frame(seed: int) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 256, (SIZE[1], SIZE[0], 3), dtype=np.uint8)


@pytest.fixture(scope="module")
def backend(tiny_vlm: Path):  # type: ignore[no-untyped-def]
    from vlm_case.context.backends.transformers_vlm import TransformersBackend

    return TransformersBackend(_settings(tiny_vlm))


def test_the_canonical_answer_is_json_the_parser_accepts() -> None:
    for context in ALL_CONTEXTS:
        text = answer_text(context)
        assert text == json.dumps(context.to_json_dict())
        assert parse_context(text) == context
    assert answer_through([]) == '{"road_surface": "'
    assert answer_through(["snow"]) == '{"road_surface": "snow", "weather": "'
    with pytest.raises(ValueError, match="weather"):
        answer_through(["dry", "snow"])


@given(
    st.integers(16, 4096),
    st.integers(16, 4096),
    st.integers(32 * 32, 2048 * 2048),
    st.sampled_from([28, 32]),
)
def test_fitted_images_keep_to_the_pixel_cap_and_the_patch_grid(
    width: int, height: int, max_pixels: int, factor: int
) -> None:
    fitted_w, fitted_h = fit_image_size(width, height, max_pixels, factor)
    assert fitted_w % factor == 0
    assert fitted_h % factor == 0
    assert factor <= fitted_w <= max(width, factor)
    assert factor <= fitted_h <= max(height, factor)
    assert fitted_w * fitted_h <= max(max_pixels, factor * factor)


def _whole_sequence_scores(
    backend: Any, inputs: dict[str, Any], candidates: list[list[int]], shared: int
) -> list[float]:
    """Each candidate's log-probability after its first ``shared`` tokens, from one plain
    forward pass over the prompt and the whole candidate (no cache)."""
    import torch

    prompt_length = inputs["input_ids"].shape[1]
    scores = []
    for tokens in candidates:
        ids = torch.cat([inputs["input_ids"], torch.tensor([tokens])], dim=1)
        types = torch.zeros((1, len(tokens)), dtype=torch.long)
        with torch.no_grad():
            logits = backend.model(
                input_ids=ids,
                attention_mask=torch.ones_like(ids),
                mm_token_type_ids=torch.cat([inputs["mm_token_type_ids"], types], 1),
                pixel_values=inputs["pixel_values"],
                image_grid_thw=inputs["image_grid_thw"],
            ).logits[0]
        logprobs = torch.log_softmax(logits.float(), dim=-1)
        scores.append(
            sum(
                float(logprobs[prompt_length + j - 1, tokens[j]])
                for j in range(shared, len(tokens))
            )
        )
    return scores


def test_constrained_scores_equal_whole_sequence_scores(backend) -> None:  # type: ignore[no-untyped-def]
    """The cached, batched label scoring gives each field the probabilities a plain forward
    pass over the prompt and each whole candidate answer gives."""
    import torch

    from vlm_case.context.backends.vlm_decoding import constrained_answer

    inputs = backend.processor.encode(_frame(1), backend.prompt)
    reading = constrained_answer(backend.model, backend.processor, inputs)
    end = backend.processor.end_of_turn_id
    chosen: list[str] = []
    for index, name in enumerate(FIELD_NAMES):
        candidates = [
            backend.processor.answer_ids(answer_through([*chosen, label]))
            + ([end] if index == len(FIELD_NAMES) - 1 else [])
            for label in field_labels(index)
        ]
        shared = 0
        while all(len(c) > shared and c[shared] == candidates[0][shared] for c in candidates):
            shared += 1
        scores = _whole_sequence_scores(backend, inputs, candidates, shared)
        expected = torch.softmax(torch.tensor(scores, dtype=torch.float64), dim=0).tolist()
        got = [reading.probabilities[name][label] for label in field_labels(index)]
        assert got == pytest.approx(expected, abs=1e-4)
        assert reading.labels[name] == field_labels(index)[int(np.argmax(expected))]
        chosen.append(reading.labels[name])
    assert parse_context(reading.text).to_json_dict() == reading.labels


def test_candidates_that_leave_the_cached_tokens_rewind_the_cache(backend) -> None:  # type: ignore[no-untyped-def]
    """A tokenizer may tokenize a longer answer differently before the point already
    cached: the cursor cuts its cache back and still scores exactly."""
    import torch

    from vlm_case.context.backends.vlm_decoding import _AnswerCursor

    inputs = backend.processor.encode(_frame(2), backend.prompt)
    with torch.inference_mode():
        cursor = _AnswerCursor(backend.model, inputs)
        first = [[40, 41, 42, 43], [40, 41, 44]]
        best, _ = cursor.choose(first, pad_id=0)
        assert cursor.fed == first[best]
        # Diverging after the first token: two fed tokens are dropped.
        second = [[40, 50, 51], [40, 52, 53, 54, 55], [40, 56]]
        _, scores = cursor.choose(second, pad_id=0)
        assert cursor.fed[0] == 40
        assert cursor.cache.get_seq_length() == inputs["input_ids"].shape[1] + len(cursor.fed)
    assert scores == pytest.approx(_whole_sequence_scores(backend, inputs, second, 1), abs=1e-4)


def test_every_constrained_answer_is_a_valid_context(backend) -> None:  # type: ignore[no-untyped-def]
    for frame_id in range(4):
        request = ContextRequest(frame_id, 0.0, _frame(frame_id), ALL_CONTEXTS[0])
        answer = backend.infer(request)
        assert validate_answer(answer, request) == ""
        assert answer.raw == answer_text(answer.context)
        for name in FIELD_NAMES:
            assert 0.0 < answer.confidence[name] <= 1.0


def test_free_generation_is_checked_by_the_parser(tiny_vlm: Path) -> None:
    """The untrained model writes noise: it is rejected with its text, never used."""
    from vlm_case.context.backends.transformers_vlm import TransformersBackend

    free = TransformersBackend(_settings(tiny_vlm, decoding=Decoding.FREE, max_new_tokens=24))
    request = ContextRequest(7, 0.0, _frame(3), ALL_CONTEXTS[0])
    answer = free.infer(request)
    assert answer.context is None
    assert answer.error.startswith("invalid answer (")
    assert answer.raw
    assert validate_answer(answer, request) != ""


@pytest.mark.parametrize(
    "image",
    [
        np.zeros((90, 160), np.uint8),
        np.zeros((90, 160, 4), np.uint8),
        np.zeros((90, 160, 3), np.float32),
        np.zeros((91, 160, 3), np.uint8),
        "frame.png",
    ],
)
def test_a_wrong_image_is_an_answer_with_its_error(backend, image: object) -> None:  # type: ignore[no-untyped-def]
    answer = backend.infer(ContextRequest(1, 0.0, image, ALL_CONTEXTS[0]))  # type: ignore[arg-type]
    assert answer.context is None
    assert "image" in answer.error


def test_a_missing_or_foreign_adapter_is_a_clear_error(tiny_vlm: Path, tmp_path: Path) -> None:
    from vlm_case.context.backends.transformers_vlm import TransformersBackend

    with pytest.raises(BackendError, match="no such folder"):
        TransformersBackend(_settings(tiny_vlm, adapter=str(tmp_path / "missing")))
    with pytest.raises(BackendError, match=r"adapter_config\.json"):
        TransformersBackend(_settings(tiny_vlm, adapter=str(tmp_path)))


def test_a_model_that_is_not_qwen3_vl_is_refused(tmp_path: Path) -> None:
    from vlm_case.context.backends.vlm_model import load_model

    (tmp_path / "config.json").write_text(json.dumps({"model_type": "bert"}))
    with pytest.raises(BackendError, match=r"Qwen3-VL"):
        load_model(str(tmp_path), device="cpu")
    with pytest.raises(BackendError, match="cannot load"):
        load_model(str(tmp_path / "nowhere"), device="cpu", local_files_only=True)


def _asks_for_its_own_code(source: Path, target: Path, file: str) -> Path:
    """A copy of a checkpoint whose ``file`` names a module of its own (which, imported,
    would leave a trace)."""
    shutil.copytree(source, target)
    trace = target / "ran.txt"
    (target / "evil.py").write_text(
        f"open({str(trace)!r}, 'w').write('ran')\nclass Evil: pass\n", encoding="utf-8"
    )
    path = target / file
    config = json.loads(path.read_text()) if path.is_file() else {}
    config["auto_map"] = {"AutoConfig": "evil.Evil", "AutoTokenizer": ["evil.Evil", None]}
    path.write_text(json.dumps(config))
    return trace


@pytest.mark.parametrize("file", ["config.json", "tokenizer_config.json"])
def test_a_checkpoint_that_asks_to_run_its_own_code_is_refused(
    tiny_vlm: Path, tmp_path: Path, file: str, capsys: pytest.CaptureFixture[str]
) -> None:
    from vlm_case.cli.main import main
    from vlm_case.context.backends.vlm_model import load_model, load_processor

    folder = tmp_path / "checkpoint"
    trace = _asks_for_its_own_code(tiny_vlm, folder, file)
    with pytest.raises(BackendError, match="never runs code"):
        load_processor(str(folder), 320 * 192)
    with pytest.raises(BackendError, match="never runs code"):
        load_model(str(folder), device="cpu")
    data = tmp_path / "data"
    data.mkdir()
    argv = ["context", "eval", "--data", str(data), "--context", "transformers"]
    code = main(["--config", str(_config_file(tmp_path, folder)), *argv])
    err = capsys.readouterr().err
    assert code in (1, 2)
    assert "never runs code" in err
    assert len(err.strip().splitlines()) == 1
    assert not trace.exists()


class _Trap:
    """Unpickled, it leaves a trace (the code a pickled weights file can carry)."""

    def __init__(self, trace: Path) -> None:
        self.trace = trace

    def __reduce__(self) -> tuple[object, tuple[str, str]]:
        return (open, (str(self.trace), "w"))


def _pickled_weights(path: Path, trace: Path) -> None:
    import pickle

    path.write_bytes(pickle.dumps({"weight": _Trap(trace)}))


def test_pickled_weights_are_refused_before_they_are_opened(tiny_vlm: Path, tmp_path: Path) -> None:
    from vlm_case.context.backends.vlm_model import check_adapter, load_model

    trace = tmp_path / "unpickled.txt"
    folder = tmp_path / "checkpoint"
    shutil.copytree(tiny_vlm, folder)
    for weights in folder.glob("*.safetensors"):
        weights.unlink()
    _pickled_weights(folder / "pytorch_model.bin", trace)
    with pytest.raises(BackendError, match=r"holds pickled weights only \(pytorch_model\.bin\)"):
        load_model(str(folder), device="cpu")
    adapter = tmp_path / "adapter"
    adapter.mkdir()
    (adapter / "adapter_config.json").write_text("{}")
    _pickled_weights(adapter / "adapter_model.bin", trace)
    with pytest.raises(BackendError, match=r"holds pickled weights only \(adapter_model\.bin\)"):
        check_adapter(adapter)
    (adapter / "adapter_model.bin").unlink()
    with pytest.raises(BackendError, match=r"no adapter_model\.safetensors"):
        check_adapter(adapter)
    assert not trace.exists()


def _config_file(tmp_path: Path, model: Path) -> Path:
    path = tmp_path / "config.yaml"
    path.write_text(f"context:\n  transformers:\n    model: {json.dumps(str(model))}\n")
    return path


@pytest.mark.parametrize(
    ("changes", "named"),
    [
        ({"device": "gpu"}, "device"),
        ({"dtype": "int8"}, "dtype"),
        ({"max_pixels": 10}, "max_pixels"),
        ({"model": " "}, "model"),
        ({"image_size": (8, 8)}, "image_size"),
        ({"max_new_tokens": 1}, "max_new_tokens"),
    ],
)
def test_bad_settings_are_named(changes: dict[str, object], named: str) -> None:
    with pytest.raises(ConfigError, match=named):
        TransformersConfig(**changes)  # type: ignore[arg-type]


def test_a_run_drives_on_the_vlms_answers(tiny_vlm: Path, renderer: object) -> None:
    """``--context transformers`` in the loop: frames from the camera, answers through the
    runner and the safeguard."""
    from vlm_case.episode.compose import run_episode
    from vlm_case.scenarios.catalogue import paper_scenario

    del renderer  # only to skip where no OpenGL context can be made
    scenario = paper_scenario("town03", "N1", 40.0)
    default = VlmCaseConfig()
    context = ContextConfig(
        backend="transformers",
        transformers=_settings(tiny_vlm, image_size=(320, 180), latency_s=1.0),
    )
    result = run_episode(scenario, config=replace(default, context=context), seed=0)
    accepted = [event for event in result.log["context_event"] if " accepted: " in event]
    assert len(accepted) >= 10
    assert not [event for event in result.log["context_event"] if "rejected" in event]


def test_bfloat16_weights_answer_validly(tiny_vlm: Path) -> None:
    """The dtype a GPU run uses (bf16) works through the same inputs (float32 pixels)."""
    from vlm_case.context.backends.transformers_vlm import TransformersBackend

    half = TransformersBackend(_settings(tiny_vlm, dtype="bfloat16"))
    assert str(next(half.model.parameters()).dtype) == "torch.bfloat16"
    request = ContextRequest(3, 0.0, _frame(5), ALL_CONTEXTS[0])
    answer = half.infer(request)
    assert validate_answer(answer, request) == ""


def test_runs_share_one_loaded_model_until_its_files_change(tiny_vlm: Path, tmp_path: Path) -> None:
    """A sweep builds a backend per run: the checkpoint loads once per process."""
    import shutil

    from vlm_case.context.backends.registry import make_backend

    copy = shutil.copytree(tiny_vlm, tmp_path / "copy")
    context = ContextConfig(backend="transformers", transformers=_settings(copy))
    first, second = make_backend(context, seed=0), make_backend(context, seed=1)
    assert first.model is second.model  # type: ignore[attr-defined]
    assert first._lock is second._lock  # type: ignore[attr-defined]
    (copy / "generation_config.json").write_text(
        (copy / "generation_config.json").read_text() + "\n"
    )
    third = make_backend(context, seed=2)
    assert third.model is not first.model  # type: ignore[attr-defined]
