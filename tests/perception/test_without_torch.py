"""Without PyTorch, training says which extra to install; inference never needs it."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from vlm_case.cli.main import main


def test_training_without_pytorch_names_the_extra(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setitem(sys.modules, "torch", None)  # import torch now raises ImportError
    code = main(["classifier", "train", "--data", str(tmp_path), "--out", str(tmp_path / "w")])
    assert code != 0
    assert "pip install 'vlm-case[train]'" in capsys.readouterr().err


def test_the_classifier_backend_never_imports_pytorch() -> None:
    script = (
        "import sys; sys.modules['torch'] = None\n"
        "import numpy as np\n"
        "from vlm_case.context.backends.registry import make_backend\n"
        "from vlm_case.context.config import ContextConfig\n"
        "backend = make_backend(ContextConfig(backend='classifier'))\n"
        "print(backend.predict(np.zeros((180, 320, 3), np.uint8))[0])\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=120, check=False
    )
    assert done.returncode == 0, done.stderr
    assert "SceneContext" in done.stdout


def test_the_vlm_commands_without_pytorch_name_the_extra(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setitem(sys.modules, "torch", None)
    code = main(["vlm", "eval", "--model", str(tmp_path), "--data", str(tmp_path)])
    assert code == 2
    assert "pip install 'vlm-case[vlm]'" in capsys.readouterr().err
    code = main(
        ["vlm", "finetune", "--model", "m", "--data", str(tmp_path), "--out", str(tmp_path / "o")]
    )
    assert code == 2
    assert "pip install 'vlm-case[vlm]'" in capsys.readouterr().err
