"""Run keys are stable: the paper's catalogue and the studies plan the runs they planned before
the package was reorganised, and configurations saved by earlier runs still load.

A key digests a run's scenario, resolved configuration (by field name) and seed with
``RESULTS_VERSION``, so a store finds its runs again only while all of these stay as they
were. The pinned values below were computed at RESULTS_VERSION 6, when the ``rti`` mode's
QPs went to its own interior-point solver instead of HPIPM (the version 1 pins, of
61d082a before the layout changed, held through the reorganisation); a deliberate change of
what a run records bumps ``RESULTS_VERSION`` and these pins with it.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import pytest

from vlm_case.analysis.reproduce import reproduce_runs
from vlm_case.config import VlmCaseConfig, dump_config, load_config
from vlm_case.experiments.runs import RESULTS_VERSION
from vlm_case.experiments.studies import friction, perception, transitions
from vlm_case.scenarios.paper import Group

DATA = Path(__file__).parent.parent / "data"

PINNED: dict[str, tuple[int, str, str]] = {
    # plan: (runs, first key, SHA-256 prefix of all keys joined by spaces, in plan order)
    "reproduce": (846, "be91d9e2c667a2ab022c6644", "6b657589f7a190c9"),
    "reproduce_quick": (76, "833a5381e163f9d5baa2907f", "b416d9f32cebd3d8"),
    "perception": (684, "4838d9ee9e0847703960f816", "0b267dcb236148e8"),
    "transitions": (144, "2dee89bd01f0aec68d2f16a1", "57b85a6e3484cad6"),
    "friction": (168, "6c6b392b8a6703988e0a2e75", "2a8bca6570749308"),
}


def _planned_keys(plan: str) -> list[str]:
    config = VlmCaseConfig()
    if plan == "reproduce":
        return [run.key for run in reproduce_runs(config, quick=False)]
    if plan == "reproduce_quick":
        return [run.key for run in reproduce_runs(config, quick=True)]
    study = {"perception": perception, "transitions": transitions, "friction": friction}[plan]
    seeds = (0,) if plan == "perception" else (0, 1, 2)  # the command line's defaults
    return [item.run.key for item in study.plan_study(config, seeds, False)]


@pytest.mark.parametrize("plan", sorted(PINNED))
def test_the_planned_run_keys_are_those_of_before(plan: str) -> None:
    assert RESULTS_VERSION == 6  # the pins belong to this version
    keys = _planned_keys(plan)
    runs, first, digest = PINNED[plan]
    assert len(keys) == runs
    assert keys[0] == first
    assert hashlib.sha256(" ".join(keys).encode()).hexdigest()[:16] == digest


@pytest.mark.parametrize("name", ["stored_run_case_mpc.yaml", "stored_run_friction_estimate.yaml"])
def test_a_config_saved_by_an_earlier_run_still_loads_unchanged(name: str) -> None:
    # Saved by `vlm-case run` at 61d082a; the tree's shape is part of every run's key.
    path = DATA / name
    config = load_config(path)
    assert dump_config(config) == path.read_text(encoding="utf-8")


def test_the_old_name_of_the_lead_braking_group_still_selects_it() -> None:
    assert Group("lead_brake") is Group.LEAD_BRAKING
    assert Group("lead_braking") is Group.LEAD_BRAKING
