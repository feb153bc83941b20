"""The command line: outputs, the JSON last line, and exit code 2 on bad input."""

from __future__ import annotations

import io
import json
import shlex
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from tests.hostile import snapshot
from vlm_case.cli.main import main


def _run(
    capsys: pytest.CaptureFixture[str], command: str | list[str], stdin: str | None = None
) -> tuple[int, str, str]:
    """Run ``vlm-case`` in-process on a command line; return (exit code, stdout, stderr)."""
    argv = shlex.split(command) if isinstance(command, str) else command
    if stdin is not None:
        sys.stdin = io.StringIO(stdin)
    try:
        code = main(list(argv))
    finally:
        sys.stdin = sys.__stdin__
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def _last_json(out: str) -> dict[str, object]:
    data = json.loads(out.strip().splitlines()[-1])
    assert isinstance(data, dict)
    return data


def test_context_map_snow_night_strong(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = _run(
        capsys,
        "context map --road-surface snow --weather clear --time-of-day night "
        "--illumination-assistance strong --json",
    )
    assert code == 0
    data = _last_json(out)
    assert data["mu"] == 0.2
    assert data["o_f"] == pytest.approx(0.8333333333)


def test_context_map_rejects_unknown_labels(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as caught:
        _run(
            capsys,
            "context map --road-surface ice --weather clear --time-of-day day "
            "--illumination-assistance none",
        )
    assert caught.value.code == 2
    assert "invalid choice: 'ice'" in capsys.readouterr().err


def test_context_parse_accepts_a_fenced_answer(capsys: pytest.CaptureFixture[str]) -> None:
    answer = (
        '```json\n{"road_surface": "snow", "weather": "clear", "time_of_day": "night", '
        '"illumination_assistance": "strong"}\n```\n'
    )
    code, out, err = _run(capsys, "context parse --json", stdin=answer)
    assert code == 0, err
    assert _last_json(out) == {
        "road_surface": "snow",
        "weather": "clear",
        "time_of_day": "night",
        "illumination_assistance": "strong",
    }


@pytest.mark.parametrize(
    ("answer", "fragment"),
    [
        ('{"road_surface": "snow"}', "missing key"),
        ("I think it is snowing.", "not valid JSON"),
        ("", "empty"),
    ],
)
def test_context_parse_invalid_answer_exits_2_with_one_line(
    capsys: pytest.CaptureFixture[str], answer: str, fragment: str
) -> None:
    code, out, err = _run(capsys, "context parse --json", stdin=answer)
    assert code == 2
    assert out == ""
    assert len(err.strip().splitlines()) == 1
    assert fragment in err


def test_envelope_reports_d_lon_margins_and_membership(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = _run(
        capsys,
        "envelope --speed-mps 25 --gap-m 200 --lead-speed-mps 25 --mu 0.2 --o-f 0.8333 "
        "--e-y-m 0.1 --accel-mps2 -1 --json",
    )
    assert code == 0
    data = _last_json(out)
    for key in (
        "d_lon_m",
        "lon_margin_m",
        "friction_margin_mps2",
        "lat_margin_left_m",
        "lat_margin_right_m",
        "in_friction",
        "in_lon",
        "in_lat",
        "in_envelope",
    ):
        assert key in data
    assert data["in_envelope"] is True
    assert data["lon_margin_m"] == pytest.approx(200.0 - float(data["d_lon_m"]))  # type: ignore[arg-type]


def test_envelope_text_output_says_which_set_is_violated(
    capsys: pytest.CaptureFixture[str],
) -> None:
    code, out, _ = _run(
        capsys,
        "envelope --speed-mps 25 --gap-m 40 --lead-speed-mps 25 --mu 0.2 --o-f 0.8333",
    )
    assert code == 0
    assert "OUTSIDE" in out
    assert "longitudinal VIOLATED" in out


@pytest.mark.parametrize(
    ("flag", "value", "fragment"),
    [
        ("--mu", "0", "--mu: must be in (0.0, 1.0]"),
        ("--mu", "1.5", "--mu: must be in"),
        ("--o-f", "1.2", "--o-f: must be in [0.0, 1.0]"),
        ("--speed-mps", "-3", "--speed-mps: must be >= 0"),
        ("--gap-m", "-1", "--gap-m: must be >= 0"),
    ],
)
def test_envelope_bad_values_exit_2_naming_the_flag(
    capsys: pytest.CaptureFixture[str], flag: str, value: str, fragment: str
) -> None:
    args = {
        "--speed-mps": "20",
        "--gap-m": "50",
        "--lead-speed-mps": "20",
        "--mu": "0.5",
        "--o-f": "1",
    }
    args[flag] = value
    argv = ["envelope"] + [item for pair in args.items() for item in pair]
    code, _, err = _run(capsys, argv)
    assert code == 2
    assert fragment in err


def test_envelope_nan_is_rejected_by_the_argument_parser(
    capsys: pytest.CaptureFixture[str],
) -> None:
    with pytest.raises(SystemExit) as caught:
        _run(
            capsys,
            "envelope --speed-mps nan --gap-m 5 --lead-speed-mps 1 --mu 0.5 --o-f 1",
        )
    assert caught.value.code == 2
    assert "not a finite number" in capsys.readouterr().err


def test_bad_config_file_exits_2_naming_the_key(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text("envelope:\n  rho_lon: 0.4\n")
    code, _, err = _run(capsys, ["--config", str(path), "demo"])
    assert code == 2
    assert "unknown key(s) rho_lon" in err


def test_config_file_changes_the_result(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    path = tmp_path / "wide.yaml"
    path.write_text("envelope:\n  standstill_gap_m: 10.0\n")
    base = [
        "envelope",
        "--speed-mps",
        "0",
        "--gap-m",
        "5",
        "--lead-speed-mps",
        "0",
        "--mu",
        "0.8",
        "--o-f",
        "1",
        "--json",
    ]
    _, default_out, _ = _run(capsys, base)
    _, wide_out, _ = _run(capsys, ["--config", str(path), *base])
    gap = float(_last_json(wide_out)["d_lon_m"]) - float(_last_json(default_out)["d_lon_m"])  # type: ignore[arg-type]
    assert gap == pytest.approx(7.0)


def test_demo_lists_every_condition(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = _run(capsys, "demo --json")
    assert code == 0
    rows = _last_json(out)["conditions"]
    assert isinstance(rows, list)
    by_id = {row["condition"]: row for row in rows}
    assert set(by_id) == {"N1", "N2", "N3", "L1", "L2", "L3", "L4", "L5", "C1", "C2", "C3"}
    gaps = [by_id[c]["d_lon_m"] for c in ("L1", "L3", "L2", "L4", "L5")]
    assert gaps == sorted(gaps)
    assert by_id["C3"]["d_lon_m"] > by_id["C2"]["d_lon_m"] > by_id["C1"]["d_lon_m"]


def test_config_command_prints_the_resolved_tree(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = _run(capsys, "config --json")
    assert code == 0
    config = _last_json(out)["config"]
    assert isinstance(config, dict)
    assert config["envelope"]["friction_margin"] == 0.85


def test_console_script_is_installed() -> None:
    executable = shutil.which("vlm-case") or str(Path(sys.executable).with_name("vlm-case"))
    completed = subprocess.run(
        [
            executable,
            "context",
            "map",
            "--road-surface",
            "wet",
            "--weather",
            "heavy_rain",
            "--time-of-day",
            "night",
            "--illumination-assistance",
            "partial",
            "--json",
        ],
        capture_output=True,
        text=True,
        check=False,
        timeout=60,
    )
    assert completed.returncode == 0, completed.stderr
    assert json.loads(completed.stdout.splitlines()[-1]) == {"mu": 0.4, "o_f": 0.5}


def test_run_writes_log_and_summary_and_plot_draws_it(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    out = tmp_path / "run"
    code, stdout, err = _run(
        capsys,
        [
            "run",
            "--town",
            "town03",
            "--scenario",
            "C1",
            "--speed-kph",
            "60",
            "--controller",
            "pure-pursuit",
            "--seed",
            "0",
            "--out",
            str(out),
            "--json",
        ],
    )
    assert code == 0, err
    summary = _last_json(stdout)
    assert summary["outcome"] == "success"
    assert (out / "log.parquet").is_file()
    assert json.loads((out / "summary.json").read_text())["outcome"] == "success"
    assert "envelope" in (out / "config.yaml").read_text()
    code, stdout, err = _run(capsys, ["plot", str(out), "--json"])
    assert code == 0, err
    png = Path(str(_last_json(stdout)["png"]))
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize(
    ("argv", "fragment"),
    [
        ("run --town town03 --scenario X1 --speed-kph 50 --out OUT", "unknown condition 'X1'"),
        ("run --town town03 --scenario N1 --speed-kph -5 --out OUT", "speed_kph: must be > 0"),
        (
            "run --town town03 --scenario N1 --speed-kph 1e9 --controller case-mpc --out OUT",
            "beyond the vehicle's top speed",
        ),
        ("plot OUT", "no log.parquet"),
    ],
)
def test_run_and_plot_bad_input_exit_2(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, argv: str, fragment: str
) -> None:
    code, _, err = _run(capsys, argv.replace("OUT", str(tmp_path / "x")))
    assert code == 2
    assert fragment in err


def test_run_overwrite_refuses_a_users_folder_and_leaves_it_whole(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    folder = tmp_path / "F"
    (folder / "sub").mkdir(parents=True)
    (folder / "thesis.tex").write_text("years of work")
    (folder / "sub" / "n.txt").write_text("notes")
    (folder / "summary.json").write_text("{}")
    before = snapshot(folder)
    argv = "run --town town03 --scenario N1 --speed-kph 30 --context oracle --overwrite --out"
    code, _, err = _run(capsys, [*argv.split(), str(folder)])
    assert code == 2
    assert "did not write" in err
    assert len(err.strip().splitlines()) == 1
    assert "Traceback" not in err
    assert snapshot(folder) == before


def test_run_rejects_unknown_towns_and_controllers(capsys: pytest.CaptureFixture[str]) -> None:
    for argv in (
        "run --town town99 --scenario N1 --speed-kph 50 --out /tmp/x",
        "run --town town03 --scenario N1 --speed-kph 50 --controller magic --out /tmp/x",
    ):
        with pytest.raises(SystemExit) as caught:
            _run(capsys, argv)
        assert caught.value.code == 2
        assert "invalid choice" in capsys.readouterr().err


def test_route_command_builds_a_csv_that_run_can_drive(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    from importlib import resources

    xodr = resources.files("vlm_case.sim").joinpath("data", "opendrive", "Town03.xodr")
    csv_path = tmp_path / "t03.csv"
    code, stdout, err = _run(
        capsys,
        [
            "route",
            "--xodr",
            str(xodr),
            "--lanes",
            "76:3,723:3,75:3",
            "--length-m",
            "200",
            "--out",
            str(csv_path),
            "--json",
        ],
    )
    assert code == 0, err
    assert _last_json(stdout)["length_m"] == pytest.approx(200.0)
    out = tmp_path / "run"
    code, stdout, err = _run(
        capsys,
        [
            "run",
            "--town",
            "town03",
            "--scenario",
            "N1",
            "--speed-kph",
            "40",
            "--route-csv",
            str(csv_path),
            "--out",
            str(out),
            "--json",
        ],
    )
    assert code == 0, err
    summary = _last_json(stdout)
    assert summary["route"] == "t03"
    assert summary["outcome"] == "success"


def test_route_command_rejects_malformed_lanes(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        _run(capsys, "route --xodr x.xodr --lanes 76-3 --length-m 10 --out x.csv")
    assert "ROAD:LANE" in capsys.readouterr().err


def _stored(directory: Path) -> tuple[dict[str, Any], dict[str, Any], Any]:
    from vlm_case.episode.storage import read_run

    run = read_run(directory)
    return run.summary, run.config, run.log


def test_an_envelope_override_reaches_the_mpc_and_reloads_bit_for_bit(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    # A larger standstill gap d_stop is an envelope parameter: the MPC's RSS rows must use
    # it, so behind the lead that stops on snow the car stops further back.
    override = tmp_path / "wide.yaml"
    override.write_text("envelope:\n  standstill_gap_m: 8.0\n")
    argv = "run --town town03 --scenario C3 --speed-kph 40 --controller case-mpc --seed 2"
    runs = {}
    for name, prefix in (
        ("default", []),
        ("wide", ["--config", str(override)]),
        ("again", ["--config", str(tmp_path / "wide" / "config.yaml")]),
    ):
        command = [*prefix, *shlex.split(argv), "--out", str(tmp_path / name)]
        code, _, err = _run(capsys, command)
        assert code == 0, err
        runs[name] = _stored(tmp_path / name)
    default, wide, again = runs["default"], runs["wide"], runs["again"]
    assert default[0]["outcome"] == wide[0]["outcome"] == "success"
    assert wide[1]["envelope"]["standstill_gap_m"] == 8.0
    assert wide[1]["controller"]["name"] == "case-mpc"
    assert wide[0]["solver"] == wide[1]["controller"]["mpc"]["solver"] == "rti"
    assert wide[2]["gap_m"][-1] >= 8.0
    assert wide[2]["gap_m"][-1] > default[2]["gap_m"][-1] + 2.0
    # Reloading the saved configuration reproduces the run bit for bit.
    assert (tmp_path / "again" / "config.yaml").read_bytes() == (
        tmp_path / "wide" / "config.yaml"
    ).read_bytes()
    for column, values in wide[2].items():
        if column != "solve_time_s":  # wall time, the one thing that may differ
            np.testing.assert_array_equal(values, again[2][column], err_msg=column)


def test_run_records_the_solver_and_refuses_one_for_pure_pursuit(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    code, _, err = _run(
        capsys,
        f"run --town town03 --scenario N1 --speed-kph 40 --solver rti --out {tmp_path / 'x'}",
    )
    assert code == 2
    assert "--solver: pure-pursuit has no solver to choose" in err
    assert not (tmp_path / "x").exists()


@pytest.mark.parametrize(
    ("where", "fragment"),
    [
        ("afile", "exists and is not a folder"),
        ("afile/run", "a parent is a file"),
        ("existing", "already exists (pass --overwrite"),
        ("/proc/vlm-case-test/run", "cannot create it"),  # absolute: not under tmp_path
    ],
)
def test_run_checks_its_output_folder_before_simulating(
    capsys: pytest.CaptureFixture[str],
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    where: str,
    fragment: str,
) -> None:
    (tmp_path / "afile").write_text("not a folder")
    (tmp_path / "existing").mkdir()
    (tmp_path / "existing" / "notes.txt").write_text("keep me")

    def never(*_: object, **__: object) -> object:
        raise AssertionError("the simulation must not start")

    monkeypatch.setattr("vlm_case.episode.compose.compose_run", never)
    code, _, err = _run(
        capsys,
        [
            "run",
            "--town",
            "town03",
            "--scenario",
            "N1",
            "--speed-kph",
            "40",
            "--out",
            str(tmp_path / where),
        ],
    )
    assert code == 2
    assert fragment in err
    assert len(err.strip().splitlines()) == 1
    assert (tmp_path / "existing" / "notes.txt").read_text() == "keep me"


def test_plot_refuses_a_folder_that_mixes_two_runs(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    base = "run --town town03 --scenario N1 --speed-kph 40 --out"
    for name in ("one", "two"):
        assert _run(capsys, f"{base} {tmp_path / name}")[0] == 0
    (tmp_path / "one" / "log.parquet").write_bytes((tmp_path / "two" / "log.parquet").read_bytes())
    code, _, err = _run(capsys, ["plot", str(tmp_path / "one")])
    assert code == 2
    assert "belongs to another run" in err
    code, _, err = _run(capsys, f"{base} {tmp_path / 'two'} --overwrite")
    assert code == 0, err


def test_duplicate_keys_in_a_config_file_exit_2(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    path = tmp_path / "twice.yaml"
    path.write_text("envelope:\n  friction_margin: 0.9\n  friction_margin: 1.0\n")
    code, _, err = _run(capsys, ["--config", str(path), "config"])
    assert code == 2
    assert "duplicate key 'friction_margin' (line 3)" in err


@pytest.mark.parametrize(
    ("flag", "value", "fragment"),
    [
        ("--speed-mps", "1e160", "beyond any road vehicle's speed"),
        ("--lead-speed-mps", "1e200", "beyond any road vehicle's speed"),
        ("--gap-m", "1e300", "beyond any road distance"),
    ],
)
def test_envelope_rejects_absurd_magnitudes(
    capsys: pytest.CaptureFixture[str], flag: str, value: str, fragment: str
) -> None:
    values = {"--speed-mps": "25", "--gap-m": "60", "--lead-speed-mps": "25"}
    values[flag] = value
    argv = ["envelope", "--mu", "0.8", "--o-f", "1"]
    for name, text in values.items():
        argv += [name, text]
    with pytest.raises(SystemExit) as caught:
        _run(capsys, argv)
    assert caught.value.code == 2
    assert fragment in capsys.readouterr().err


def test_a_route_csv_with_an_absurd_curvature_exits_2(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    from vlm_case.sim.route import ROUTE_COLUMNS, load_route, write_route_csv

    route = load_route("town03", run_up_m=0.0, extension_m=0.0)
    samples = {name: np.array(getattr(route, name), dtype=float) for name in ROUTE_COLUMNS}
    samples["curvature_1pm"][100:104] = 1e6
    path = tmp_path / "absurd.csv"
    write_route_csv(samples, path)
    code, _, err = _run(
        capsys,
        f"run --town town03 --scenario N1 --speed-kph 40 --controller case-mpc "
        f"--route-csv {path} --out {tmp_path / 'run'}",
    )
    assert code == 2
    assert "is beyond any road" in err
    assert not (tmp_path / "run").exists()


def test_a_route_file_that_is_not_text_exits_2_naming_it(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    path = tmp_path / "latin1.csv"
    path.write_bytes("s_m,x_m\n0,caf\xe9\n".encode("latin-1"))
    code, _, err = _run(
        capsys,
        f"run --town town03 --scenario N1 --speed-kph 40 --route-csv {path} "
        f"--out {tmp_path / 'run'}",
    )
    assert code == 2
    assert f"{path}: not a UTF-8 text file" in err


def test_run_takes_the_context_backend_and_the_safeguard_from_the_command_line(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    noisy = tmp_path / "noisy.yaml"  # a VLM that reads the surface right half the time
    noisy.write_text("context:\n  surrogate:\n    road_surface_accuracy: 0.5\n")
    argv = "run --town town03 --scenario C2 --speed-kph 40 --controller case-mpc --seed 3"
    runs = {}
    for guard in ("on", "off"):
        out = tmp_path / guard
        command = ["--config", str(noisy), *shlex.split(argv), "--out", str(out)]
        code, text, err = _run(capsys, [*command, "--context", "surrogate", "--safeguard", guard])
        assert code == 0, err
        assert f"context surrogate (safeguard {guard})" in text
        runs[guard] = _stored(out)
    summary, config, log = runs["off"]
    assert (summary["context_backend"], summary["safeguard"]) == ("surrogate", False)
    assert config["context"]["backend"] == "surrogate"
    assert config["context"]["safeguard"]["enabled"] is False
    assert config["context"]["surrogate"]["road_surface_accuracy"] == 0.5
    held = [event for event in runs["on"][2]["context_event"] if "held" in event]
    assert held  # the safeguard held back wrong relaxing answers...
    assert not any("held" in event for event in log["context_event"])  # ...raw, none
    # The stored configuration brings the same choices back.
    again = tmp_path / "again"
    code, _, err = _run(
        capsys,
        [
            "--config",
            str(tmp_path / "off" / "config.yaml"),
            *shlex.split(argv),
            "--out",
            str(again),
        ],
    )
    assert code == 0, err
    np.testing.assert_array_equal(_stored(again)[2]["mu_used"], log["mu_used"])
