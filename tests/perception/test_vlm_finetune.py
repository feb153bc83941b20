"""LoRA fine-tuning of the tiny offline Qwen3-VL on frames rendered here."""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import pytest

from tests.hostile import snapshot
from vlm_case.cli.main import main
from vlm_case.context.answer import answer_text
from vlm_case.context.backends.config import TransformersConfig
from vlm_case.context.backends.vlm_model import load_model, load_processor
from vlm_case.dataset.records import load_split
from vlm_case.dataset.render import render_dataset
from vlm_case.perception.config import FinetuneConfig
from vlm_case.perception.evaluate import evaluate_folder, read_frame_image
from vlm_case.perception.finetune import finetune
from vlm_case.perception.lora_targets import lora_target_modules
from vlm_case.perception.vlm_examples import IGNORED, training_example
from vlm_case.validation import InvalidInputError

pytest.importorskip("peft")

PIXELS = 320 * 192
FIELDS = ("road_surface", "weather", "time_of_day", "illumination_assistance")


@pytest.fixture(scope="module")
def handful(tmp_path_factory: pytest.TempPathFactory, renderer: object) -> Path:
    """Six rendered frames with labels as different as possible, as train, val and test."""
    del renderer  # only to skip where no OpenGL context can be made
    rendered = tmp_path_factory.mktemp("rendered") / "data"
    render_dataset(rendered, 24, (320, 180), seed=3, workers=2, progress=None)
    rows = [
        json.loads(line)
        for split in ("train", "val", "test")
        for line in (rendered / f"{split}.jsonl").read_text().splitlines()
    ]
    picked = [rows[0]]
    while len(picked) < 6:
        picked.append(
            max(
                (row for row in rows if row not in picked),
                key=lambda row: min(sum(row[k] != p[k] for k in FIELDS) for p in picked),
            )
        )
    folder = tmp_path_factory.mktemp("handful")
    for row in picked:
        row["image"] = str(rendered / row["image"])
    lines = "".join(json.dumps(row) + "\n" for row in picked)
    for split in ("train", "val", "test"):
        (folder / f"{split}.jsonl").write_text(lines)
    return folder


def _settings(**changes: Any) -> FinetuneConfig:
    base = {
        "steps": 300,
        "learning_rate": 1e-2,
        "warmup_steps": 5,
        "grad_accumulation": 1,
        "last_layers": 4,
        "eval_every": 100,
        "dropout": 0.0,
        "max_pixels": PIXELS,
        "device": "cpu",
    }
    return FinetuneConfig(**{**base, **changes})


def test_the_loss_is_on_the_answer_only(tiny_vlm: Path, handful: Path) -> None:
    processor = load_processor(str(tiny_vlm), PIXELS)
    frame = load_split(handful, "train")[0]
    example = training_example(processor, read_frame_image(frame), frame.context)
    labels = example["labels"][0].tolist()
    ids = example["input_ids"][0].tolist()
    answer_start = next(i for i, label in enumerate(labels) if label != IGNORED)
    prompt = processor.encode(read_frame_image(frame), "x")  # any prompt: same image tokens
    assert answer_start > int(prompt["mm_token_type_ids"].sum())  # image and prompt masked
    assert all(label == IGNORED for label in labels[:answer_start])
    assert labels[answer_start:] == ids[answer_start:]
    answer = processor.tokenizer.decode(ids[answer_start:])
    assert answer == answer_text(frame.context) + "<|im_end|>"
    assert int(example["mm_token_type_ids"][0, answer_start:].sum()) == 0


def test_lora_targets_exactly_q_and_v_of_the_last_layers(tiny_vlm: Path) -> None:
    from peft import LoraConfig, get_peft_model

    model = load_model(str(tiny_vlm), device="cpu")
    targets = lora_target_modules(model, 2)
    assert targets == [
        f"model.language_model.layers.{layer}.self_attn.{projection}"
        for layer in (2, 3)
        for projection in ("q_proj", "v_proj")
    ]
    adapted = get_peft_model(model, LoraConfig(r=4, lora_alpha=8, target_modules=targets))
    trained = {name for name, p in adapted.named_parameters() if p.requires_grad}
    owners = {name.split(".lora_")[0].removeprefix("base_model.model.") for name in trained}
    assert owners == set(targets)
    assert all(".lora_A." in name or ".lora_B." in name for name in trained)
    for bad in (0, 5):
        with pytest.raises(ValueError, match="last_layers"):
            lora_target_modules(model, bad)


def test_fine_tuning_teaches_the_frames_and_the_adapter_merges(
    tiny_vlm: Path, handful: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from vlm_case.context.backends.transformers_vlm import TransformersBackend

    zero_shot = evaluate_folder(
        TransformersBackend(
            TransformersConfig(model=str(tiny_vlm), device="cpu", max_pixels=PIXELS)
        ),
        handful,
        "test",
    )
    out = tmp_path / "run"
    report = finetune(str(tiny_vlm), handful, out, _settings())
    assert report.steps == 300
    assert (out / "best" / "adapter_config.json").is_file()
    history = [json.loads(line) for line in (out / "history.jsonl").read_text().splitlines()]
    assert [r["step"] for r in history] == list(range(1, 301))
    assert history[-1]["loss"] < history[0]["loss"] / 20
    # Read back through the CLI with the best adapter: the frames it was taught.
    code = main(
        [
            "vlm", "eval", "--model", str(tiny_vlm), "--adapter", str(out / "best"),
            "--data", str(handful), "--split", "test", "--device", "cpu",
            "--max-pixels", str(PIXELS), "--json",
        ]
    )  # fmt: skip
    assert code == 0
    tuned = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert tuned["all_fields_accuracy"] == pytest.approx(report.best_val_accuracy)
    # Every frame right on every field (the run reached it at step 200 here); zero-shot,
    # the random model gets at most one of them.
    assert tuned["all_fields_accuracy"] == 1.0
    assert zero_shot.all_fields_accuracy <= 1 / 6

    merged = tmp_path / "merged"
    assert (
        main(
            [
                "vlm",
                "merge",
                "--model",
                str(tiny_vlm),
                "--adapter",
                str(out / "best"),
                "--out",
                str(merged),
            ]
        )
        == 0
    )
    with_adapter = TransformersBackend(
        TransformersConfig(
            model=str(tiny_vlm), adapter=str(out / "best"), device="cpu", max_pixels=PIXELS
        )
    )
    folded = TransformersBackend(
        TransformersConfig(model=str(merged), device="cpu", max_pixels=PIXELS)
    )
    for frame in load_split(handful, "test"):
        image = read_frame_image(frame)
        context_a, confidence_a = with_adapter.predict(image)
        context_b, confidence_b = folded.predict(image)
        assert context_a == context_b
        for name in FIELDS:
            assert confidence_a[name] == pytest.approx(confidence_b[name], abs=1e-4)


class _InterruptError(Exception):
    pass


class _StopAfter:
    """A progress stream that interrupts the run once it reports step ``last`` (its
    checkpoint written, as a kill after a checkpoint would leave it)."""

    def __init__(self, last: int) -> None:
        self.last = last

    def write(self, text: str) -> int:
        if text.startswith(f"step {self.last}/"):
            raise _InterruptError
        return len(text)

    def flush(self) -> None:
        pass


def test_an_interrupted_run_resumes_to_the_same_adapter(
    tiny_vlm: Path, handful: Path, tmp_path: Path
) -> None:
    from safetensors.torch import load_file

    settings = _settings(steps=6, eval_every=2, dropout=0.1)
    straight = tmp_path / "straight"
    finetune(str(tiny_vlm), handful, straight, settings)
    resumed = tmp_path / "resumed"
    with pytest.raises(_InterruptError):
        finetune(str(tiny_vlm), handful, resumed, settings, progress=_StopAfter(4))  # type: ignore[arg-type]
    assert json.loads((resumed / "finetune.json").read_text())["status"] == "running"
    report = finetune(str(tiny_vlm), handful, resumed, settings)
    assert report.resumed_from == 4
    a = load_file(str(straight / "last" / "adapter_model.safetensors"))
    b = load_file(str(resumed / "last" / "adapter_model.safetensors"))
    assert a.keys() == b.keys()
    for key in a:
        assert (a[key] - b[key]).abs().max() < 1e-6, key
    steps = [
        json.loads(line)["step"] for line in (resumed / "history.jsonl").read_text().splitlines()
    ]
    assert steps == [1, 2, 3, 4, 5, 6]


def test_other_settings_or_a_foreign_folder_are_refused(
    tiny_vlm: Path, handful: Path, tmp_path: Path
) -> None:
    out = tmp_path / "run"
    finetune(str(tiny_vlm), handful, out, _settings(steps=1, eval_every=1))
    with pytest.raises(InvalidInputError, match="rank"):
        finetune(str(tiny_vlm), handful, out, _settings(steps=1, eval_every=1, rank=8))
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("mine")
    with pytest.raises(InvalidInputError, match="did not write"):
        finetune(str(tiny_vlm), handful, foreign, _settings(steps=1), overwrite=True)
    assert (foreign / "notes.txt").read_text() == "mine"
    shutil.rmtree(out)


def test_overwrite_deletes_only_a_fine_tuning_folder_and_only_after_the_model_loads(
    tiny_vlm: Path, handful: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "run"
    finetune(str(tiny_vlm), handful, out, _settings(steps=1, eval_every=1))
    # A missing model is found before the folder is touched.
    before = snapshot(out)
    capsys.readouterr()
    argv = ["vlm", "finetune", "--model", str(tmp_path / "no-model"), "--data", str(handful)]
    code = main([*argv, "--out", str(out), "--overwrite", "--device", "cpu"])
    err = capsys.readouterr().err
    assert code in (1, 2)
    assert "Traceback" not in err
    assert len(err.strip().splitlines()) == 1
    assert snapshot(out) == before
    # A user's file beside the run: the folder is refused whole.
    (out / "thesis.tex").write_text("years of work")
    before = snapshot(out)
    with pytest.raises(InvalidInputError, match=r"did not write \(thesis.tex\)"):
        finetune(str(tiny_vlm), handful, out, _settings(steps=1), overwrite=True)
    assert snapshot(out) == before
    # A folder with a marker of someone else's making and a subfolder of theirs.
    foreign = tmp_path / "foreign"
    (foreign / "sub").mkdir(parents=True)
    (foreign / "sub" / "n.txt").write_text("notes")
    (foreign / "finetune.json").write_text('{"identity": {}}')
    before = snapshot(foreign)
    with pytest.raises(InvalidInputError, match="did not write"):
        finetune(str(tiny_vlm), handful, foreign, _settings(steps=1), overwrite=True)
    assert snapshot(foreign) == before
    # The tool's own folder is restarted.
    (out / "thesis.tex").unlink()
    report = finetune(
        str(tiny_vlm), handful, out, _settings(steps=1, eval_every=1, seed=5), overwrite=True
    )
    assert report.resumed_from == 0
    assert json.loads((out / "finetune.json").read_text())["status"] == "done"


@pytest.mark.parametrize(("extra", "named"), [(["--steps", "0"], "steps"), ([], "train.jsonl")])
def test_bad_arguments_exit_2(
    tiny_vlm: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    extra: list[str],
    named: str,
) -> None:
    out = str(tmp_path / "o")
    argv = ["vlm", "finetune", "--model", str(tiny_vlm), "--data", str(tmp_path), "--out", out]
    assert main([*argv, *extra]) == 2
    assert named in capsys.readouterr().err
