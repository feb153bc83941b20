"""Hostile user files end in bounded time and memory with exit 2 and one line naming them.

Each test builds its hostile input itself: YAML alias bombs in any value, special files
(FIFOs, devices), huge sparse files, unhashable keys, deep nesting, huge integers, oversized
CSV fields, and paths that cannot be printed as they are. Each runs the real command line in a
process of its own (:func:`tests.hostile.run_cli`), killed if it does not answer.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from tests.hostile import assert_refused, run_cli, snapshot
from vlm_case.user_files import YAML_MAX_DEPTH, load_yaml_text
from vlm_case.validation import ConfigError

BOMB = (
    "[&a [lol, lol, lol, lol, lol, lol, lol, lol, lol], "
    + ", ".join(
        f"&{name} [{', '.join([f'*{previous}'] * 9)}]"
        for previous, name in zip("abcdefgh", "bcdefghi", strict=True)
    )
    + "]"
)
"""A flow list of about 350 bytes whose last item stands for 9**9 strings (9 levels of 9x)."""

SCENARIO = {
    "id": "x",
    "route": "town03",
    "condition": "N1",
    "target_speed_kph": "40",
}


def _scenario_file(path: Path, **values: str) -> Path:
    entry = {**SCENARIO, **values}
    body = "".join(f"    {key}: {value}\n" for key, value in entry.items())
    path.write_text("scenarios:\n  - " + body.lstrip(), encoding="utf-8")
    return path


def _sweep(scenarios: Path | str, store: Path) -> list[str | bytes]:
    return [
        "experiment",
        "run",
        "--scenarios",
        str(scenarios),
        "--controllers",
        "pure-pursuit",
        "--seeds",
        "0",
        "--context",
        "oracle",
        "--store",
        str(store),
        "--no-progress",
    ]


def _run_with_route(route: Path | str, out: Path) -> list[str | bytes]:
    return [
        "run",
        "--town",
        "town03",
        "--scenario",
        "N1",
        "--speed-kph",
        "30",
        "--context",
        "oracle",
        "--route-csv",
        str(route),
        "--out",
        str(out),
    ]


def test_the_bomb_is_one() -> None:
    """The test input is what it says: small, and far too large once expanded."""
    assert len(BOMB) < 400
    with pytest.raises(ConfigError, match="expand to more than"):
        load_yaml_text(f"x: {BOMB}\n", "f")


@pytest.mark.parametrize(
    "field",
    ["envelope.standstill_gap_m", "context.openai.model", "controller.name", "vehicle.mass_kg"],
)
def test_an_alias_bomb_in_a_configuration_value_is_refused_at_once(
    tmp_path: Path, field: str
) -> None:
    *sections, key = field.split(".")
    text = "".join(f"{'  ' * depth}{name}:\n" for depth, name in enumerate(sections))
    text += f"{'  ' * len(sections)}{key}: {BOMB}\n"
    config = tmp_path / "config.yaml"
    config.write_text(text, encoding="utf-8")
    ran = run_cli(["--config", str(config), "config"], tmp_path, timeout_s=30)
    assert_refused(ran, "config.yaml", "aliases", max_mib=600)


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("target_speed_kph", BOMB),
        ("id", BOMB),
        ("condition", BOMB),
        ("route", f"{{csv: {BOMB}}}"),
        ("lead", f"{{profile: brake_to_stop, speed_kph: 40, brake_model: {BOMB}}}"),
        ("surfaces", f"[{{from_m: 10, surface: {BOMB}}}]"),
    ],
)
def test_an_alias_bomb_in_a_scenario_value_is_refused_at_once(
    tmp_path: Path, field: str, value: str
) -> None:
    scenarios = _scenario_file(tmp_path / "s.yaml", **{field: value})
    ran = run_cli(_sweep(scenarios, tmp_path / "store"), tmp_path, timeout_s=30)
    assert_refused(ran, "s.yaml", "aliases", max_mib=600)
    assert not (tmp_path / "store").exists()


def _fifo(path: Path) -> Path:
    os.mkfifo(path)
    return path


@pytest.mark.parametrize("role", ["config", "scenarios", "route-csv", "csv-in-scenarios"])
def test_a_fifo_is_refused_without_blocking(tmp_path: Path, role: str) -> None:
    fifo = _fifo(tmp_path / "pipe")
    if role == "config":
        args: list[str | bytes] = ["--config", str(fifo), "config"]
    elif role == "scenarios":
        args = _sweep(fifo, tmp_path / "store")
    elif role == "route-csv":
        args = _run_with_route(fifo, tmp_path / "out")
    else:
        scenarios = _scenario_file(tmp_path / "s.yaml", route="{csv: pipe}")
        args = _sweep(scenarios, tmp_path / "store")
    ran = run_cli(args, tmp_path, timeout_s=30)
    assert_refused(ran, "pipe", "FIFO")
    assert not (tmp_path / "store").exists()
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("device", ["/dev/zero", "/dev/urandom"])
@pytest.mark.parametrize("role", ["config", "scenarios", "route-csv"])
def test_a_device_is_refused_without_reading_it(tmp_path: Path, device: str, role: str) -> None:
    if not Path(device).exists():
        pytest.skip(f"{device} is not on this machine")
    if role == "config":
        args: list[str | bytes] = ["--config", device, "config"]
    elif role == "scenarios":
        args = _sweep(device, tmp_path / "store")
    else:
        args = _run_with_route(device, tmp_path / "out")
    ran = run_cli(args, tmp_path, timeout_s=30)
    assert_refused(ran, device, "character device", max_mib=600)


@pytest.mark.parametrize("role", ["config", "scenarios", "route-csv"])
def test_a_two_gigabyte_sparse_file_is_refused_before_reading(tmp_path: Path, role: str) -> None:
    huge = tmp_path / "huge.txt"
    with huge.open("wb") as stream:
        stream.truncate(2 << 30)  # sparse: no disk used
    if role == "config":
        args: list[str | bytes] = ["--config", str(huge), "config"]
    elif role == "scenarios":
        args = _sweep(huge, tmp_path / "store")
    else:
        args = _run_with_route(huge, tmp_path / "out")
    ran = run_cli(args, tmp_path, timeout_s=30)
    assert_refused(ran, "huge.txt", "2147483648 bytes, over the", max_mib=600)


@pytest.mark.parametrize(
    ("text", "named"),
    [
        ("? [1, 2]\n: 3\n", "a key must be a name"),
        ("envelope:\n  ? {a: 1}\n  : 3\n", "a key must be a name"),
        ("envelope:\n  standstill_gap_m: " + "[" * 50_000 + "]" * 50_000 + "\n", "nested deeper"),
        (
            "envelope:\n  standstill_gap_m: " + "[" * (YAML_MAX_DEPTH + 1) + "]" * 65 + "\n",
            "nested deeper",
        ),
        ("envelope:\n  standstill_gap_m: " + "9" * 400 + "\n", "too large for a number"),
        ("envelope:\n  standstill_gap_m: " + "9" * 5000 + "\n", "line 2: Exceeds the limit"),
        ("a: &a [*a]\n", "refers to itself"),
    ],
    ids=["list-key", "mapping-key", "deep-50000", "deep-65", "400-digits", "5000-digits", "loop"],
)
def test_a_malformed_configuration_is_one_line_naming_the_file(
    tmp_path: Path, text: str, named: str
) -> None:
    config = tmp_path / "bad.yaml"
    config.write_text(text, encoding="utf-8")
    ran = run_cli(["--config", str(config), "config"], tmp_path, timeout_s=30)
    assert_refused(ran, "bad.yaml", named)


def test_a_400_digit_speed_in_a_scenario_names_its_field(tmp_path: Path) -> None:
    scenarios = _scenario_file(tmp_path / "s.yaml", target_speed_kph="9" * 400)
    ran = run_cli(_sweep(scenarios, tmp_path / "store"), tmp_path, timeout_s=30)
    assert_refused(ran, "s.yaml", "scenarios[0].target_speed_kph", "too large")


def test_a_field_path_is_named_once(tmp_path: Path) -> None:
    scenarios = _scenario_file(tmp_path / "s.yaml", surfaces="[{from_m: .inf, surface: snow}]")
    ran = run_cli(_sweep(scenarios, tmp_path / "store"), tmp_path, timeout_s=30)
    assert_refused(ran, "s.yaml", "scenarios[0].surfaces[0].from_m: must be finite")
    assert ran.err.count("scenarios[0]") == 1


def test_a_csv_field_over_the_csv_limit_is_one_line(tmp_path: Path) -> None:
    route = tmp_path / "route.csv"
    header = "s_m,x_m,y_m,heading_rad,curvature_1pm,lane_width_m\n"
    route.write_text(header + "0," + "1" * 200_000 + ",0,0,0,3.5\n", encoding="utf-8")
    ran = run_cli(_run_with_route(route, tmp_path / "out"), tmp_path, timeout_s=30)
    assert_refused(ran, "route.csv", "not a route CSV")
    assert len(ran.err) < 500


def test_a_route_value_that_is_not_a_number_is_named_by_line(tmp_path: Path) -> None:
    route = tmp_path / "route.csv"
    header = "s_m,x_m,y_m,heading_rad,curvature_1pm,lane_width_m\n"
    route.write_text(header + "0,0,0,0,0,3.5\n1," + "x" * 5000 + ",0,0,0,3.5\n")
    ran = run_cli(_run_with_route(route, tmp_path / "out"), tmp_path, timeout_s=30)
    assert_refused(ran, "route.csv", "line 3", "is not a number")
    assert len(ran.err) < 500


def test_yaml_1_2_floats_are_numbers() -> None:
    """``1.0e308`` and ``1e-3`` are floats (YAML 1.1 would read them as strings); ``1e999``
    is then refused as not finite, not as "not a number"."""
    assert load_yaml_text("a: 1.0e308\nb: 1e-3\nc: -2E+2\nd: 1_000\n", "f") == {
        "a": 1.0e308,
        "b": 1e-3,
        "c": -200.0,
        "d": 1000,
    }
    assert load_yaml_text("a: 1e3x\nb: e3\n", "f") == {"a": "1e3x", "b": "e3"}


def test_an_infinite_float_names_its_field(tmp_path: Path) -> None:
    config = tmp_path / "c.yaml"
    config.write_text("envelope:\n  standstill_gap_m: 1.0e999\n", encoding="utf-8")
    ran = run_cli(["--config", str(config), "config"], tmp_path, timeout_s=30)
    assert_refused(ran, "c.yaml", "envelope.standstill_gap_m", "finite")


@pytest.mark.parametrize(
    "name", [b"bad\xffname.yaml", b"new\nline.yaml"], ids=["not-utf8", "newline"]
)
def test_a_path_that_cannot_print_as_it_is_is_named_escaped(tmp_path: Path, name: bytes) -> None:
    path = os.fsencode(tmp_path) + b"/" + name
    with open(path, "wb") as stream:
        stream.write(b"envelope: [1\n")  # not valid YAML
    ran = run_cli([b"--config", path, b"config"], tmp_path, timeout_s=30)
    escaped = "bad\\udcffname.yaml" if b"\xff" in name else "new\\x0aline.yaml"
    assert_refused(ran, escaped, "not valid YAML")


def test_a_nul_in_a_path_names_the_path(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from vlm_case.cli.main import main

    before = snapshot(tmp_path)
    assert main(["--config", str(tmp_path / "a\x00b.yaml"), "config"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert "a\\x00b.yaml: not a usable path" in err
    assert snapshot(tmp_path) == before


def _run_n1(out: Path, *more: str) -> list[str | bytes]:
    base = ["run", "--town", "town03", "--scenario", "N1", "--context", "oracle"]
    return [*base, "--out", str(out), *more]


def test_a_speed_that_would_run_for_hours_is_refused(tmp_path: Path) -> None:
    ran = run_cli(_run_n1(tmp_path / "out", "--speed-kph", "0.1"), tmp_path, timeout_s=60)
    assert_refused(ran, "target speed 0.1 km/h is below the 5 km/h")
    assert not (tmp_path / "out").exists()
    scenarios = _scenario_file(
        tmp_path / "s.yaml", condition="C1", lead="{profile: constant_speed, speed_kph: 1}"
    )
    ran = run_cli(_sweep(scenarios, tmp_path / "store"), tmp_path, timeout_s=60)
    assert_refused(ran, "lead speed 1 km/h is below the 5 km/h")
    assert not (tmp_path / "store").exists()


@pytest.mark.parametrize("seed", [str(2**63), "-1", str(10**30)])
def test_a_seed_outside_the_stored_range_is_refused_before_anything_runs(
    tmp_path: Path, seed: str
) -> None:
    ran = run_cli(_run_n1(tmp_path / "out", "--speed-kph", "30", "--seed", seed), tmp_path)
    assert_refused(ran, "--seed: must be an integer from 0 to 2**63 - 1")
    assert not (tmp_path / "out").exists()
    scenarios = _scenario_file(tmp_path / "s.yaml")
    args = [*_sweep(scenarios, tmp_path / "store")]
    args[args.index("--seeds") + 1] = seed
    ran = run_cli(args, tmp_path)
    assert_refused(ran, "seeds: must be an integer from 0 to 2**63 - 1")
    assert not (tmp_path / "store").exists()


# Output paths: nothing of the user's is replaced, written through a link or left half-done.


def _in_process(capsys: pytest.CaptureFixture[str], argv: list[str]) -> tuple[int, str]:
    from vlm_case.cli.main import main

    code = main(argv)
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    return code, err


@pytest.mark.parametrize("out", [".", "..", "/"])
def test_a_run_never_replaces_the_working_folder_or_its_parents(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], out: str
) -> None:
    work = tmp_path / "work"
    work.mkdir()
    (work / "thesis.tex").write_text("years of work")
    monkeypatch.chdir(work)
    before = snapshot(tmp_path)
    code, err = _in_process(
        capsys, [*map(str, _run_n1(Path(out), "--speed-kph", "30")), "--overwrite"]
    )
    assert code == 2
    assert "working folder" in err or "names no run folder" in err
    assert snapshot(tmp_path) == before  # no staging folder left behind


def test_a_name_too_long_for_the_file_system_is_refused_first(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    before = snapshot(tmp_path)
    code, err = _in_process(
        capsys, [*map(str, _run_n1(tmp_path / ("r" * 300), "--speed-kph", "30"))]
    )
    assert code == 2
    assert "may have at most 200 bytes" in err
    assert snapshot(tmp_path) == before


def test_tables_and_figures_into_a_file_are_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from vlm_case.experiments.store import ResultStore

    ResultStore(tmp_path / "store").close()
    target = tmp_path / "notes.txt"
    target.write_text("mine")
    for command in ("tables", "figures"):
        argv = ["experiment", command, "--store", str(tmp_path / "store"), "--out", str(target)]
        code, err = _in_process(capsys, argv)
        assert code == 2
        assert "notes.txt: exists and is not a folder" in err
    assert target.read_text() == "mine"


def _render(out: Path, *more: str) -> list[str]:
    return ["render", "--town", "town03", "--scenario", "N1", "--out", str(out), *more]


def test_render_route_and_plot_never_write_through_a_link_or_over_a_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    victim = tmp_path / "victim.txt"
    victim.write_text("someone else's")
    link = tmp_path / "frame.png"
    link.symlink_to(victim)
    existing = tmp_path / "old.png"
    existing.write_text("kept")
    xodr = tmp_path / "map.xodr"
    xodr.write_text("<OpenDRIVE/>")
    route = ["route", "--xodr", str(xodr), "--lanes", "1:1", "--length-m", "100", "--out"]
    plot = ["plot", str(tmp_path / "some-run"), "--out"]
    before = snapshot(tmp_path)
    for argv, named in [
        (_render(link), "symbolic link"),
        (_render(link, "--overwrite"), "symbolic link"),
        (_render(existing), "already exists (pass --overwrite"),
        ([*route, str(link)], "symbolic link"),
        ([*route, str(existing)], "already exists (pass --overwrite"),
        ([*plot, str(link), "--overwrite"], "symbolic link"),
        ([*plot, str(existing)], "already exists (pass --overwrite"),
    ]:
        code, err = _in_process(capsys, argv)
        assert code == 2, argv
        assert named in err, (argv, err)
    assert snapshot(tmp_path) == before


# Writes that fail (a full disk, a file-size limit): one line, exit 1, nothing half-written.


def _full_disk(*_: object, **__: object) -> None:
    raise OSError(28, "No space left on device")


def test_a_store_write_that_fails_stops_the_sweep_in_one_line_and_keeps_the_store_whole(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import vlm_case.experiments.store as store_module
    from vlm_case.experiments.store import ResultStore

    real = store_module._write_atomically
    calls = {"n": 0}

    def second_write_fails(path: Path, data: bytes) -> None:
        calls["n"] += 1
        if calls["n"] == 2:
            _full_disk()
        real(path, data)

    monkeypatch.setattr(store_module, "_write_atomically", second_write_fails)
    scenarios = _scenario_file(tmp_path / "s.yaml")
    argv = [str(a) for a in _sweep(scenarios, tmp_path / "store")]
    argv[argv.index("--seeds") + 1 : argv.index("--seeds") + 2] = ["0", "1", "2"]
    argv[argv.index("--controllers") + 1] = "pure-pursuit"
    code, err = _in_process(capsys, [*argv, "--workers", "1"])
    assert code == 1
    assert "cannot be written (No space left on device)" in err
    assert "the store holds every run stored before it, whole" in err
    with ResultStore(tmp_path / "store", read_only=True) as store:
        assert len(store) == 1
        assert store.lost_keys() == set()
        assert not store.orphan_logs()
    monkeypatch.setattr(store_module, "_write_atomically", real)
    _in_process_ok(capsys, [*argv, "--workers", "1"])
    with ResultStore(tmp_path / "store", read_only=True) as store:
        assert len(store) == 3


def _in_process_ok(capsys: pytest.CaptureFixture[str], argv: list[str]) -> tuple[int, str]:
    from vlm_case.cli.main import main

    code = main(argv)
    assert code == 0, capsys.readouterr().err
    return code, capsys.readouterr().err


def test_a_run_folder_that_cannot_be_written_leaves_nothing(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """The disk fills while the run's files are written (its log is already there)."""
    real = Path.write_text

    def summary_fails(self: Path, *args: object, **kwargs: object) -> int:
        if self.name == "summary.json":
            _full_disk()
        return real(self, *args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(Path, "write_text", summary_fails)
    before = snapshot(tmp_path)
    argv = [str(a) for a in _run_n1(tmp_path / "run", "--speed-kph", "30")]
    code, err = _in_process(capsys, argv)
    assert code == 1
    assert "run: its files: cannot be written (No space left on device)" in err
    assert "nothing was written there" in err
    assert snapshot(tmp_path) == before  # no run folder, no staging folder


def test_a_dataset_frame_that_cannot_be_written_is_one_line(
    tmp_path: Path, renderer: object
) -> None:
    """A real failure, in the render workers: a file-size limit (RLIMIT_FSIZE) that the
    images exceed and the small files do not."""
    import resource
    import signal
    import subprocess
    import sys

    del renderer

    def limit_file_size() -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write then fails with EFBIG
        resource.setrlimit(resource.RLIMIT_FSIZE, (8_000, 8_000))

    out = tmp_path / "data"
    command = [sys.executable, "-m", "vlm_case", "dataset", "render", "--n", "4"]
    command += ["--size", "320x180", "--workers", "1", "--out", str(out), "--quiet"]
    done = subprocess.run(
        command, capture_output=True, text=True, timeout=300, preexec_fn=limit_file_size
    )
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 1, done.stderr[-2000:]
    assert len(lines) == 1, done.stderr[-2000:]
    assert "cannot be written (File too large)" in lines[0]
    assert "rerun to resume" in lines[0]
    assert not [p for p in (out / "images").iterdir() if p.name.startswith(".")]
