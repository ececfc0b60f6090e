"""The CLI: run / compare / tune, clean one-line errors, and the embedding example."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from snippets import tiny_scenario
from tipguard.cli import main
from tipguard.cli.commands.tune import aggregate, parse_sweep, recommend
from tipguard.errors import ValidationError

ROOT = Path(__file__).resolve().parents[1]

TINY = tiny_scenario(0.5)


def cli(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "tipguard", *args], cwd=cwd,
                          capture_output=True, text=True, timeout=600)


@pytest.fixture
def setup(tmp_path: Path) -> tuple[Path, Path]:
    sc = tmp_path / "tiny.toml"
    sc.write_text(TINY)
    pre = tmp_path / "pt.toml"
    pre.write_text('controller = "passthrough"\n')
    return sc, pre


@pytest.mark.parametrize(
    ("content", "field"),
    [
        (TINY.replace("duration = 0.5", "duration = -2"), "scenario.duration"),
        (TINY.replace("[arm]", "[arm]\nwrist_deg = 3"), "arm.wrist_deg"),
        (TINY.replace("twist = [0.5, 0.0, 0.0]", "twist = [0.5, 0.0]"), "timeline[0].twist"),
        (TINY + "[[events]]\nt = 0.2\nkind = \"payload\"\nmass = \"heavy\"\n", "events[0].mass"),
        ("[scenario\n", "syntax"),
    ],
)
def test_bad_scenario_is_one_clear_line(setup, tmp_path: Path, content: str, field: str):
    bad = tmp_path / "bad.toml"
    bad.write_text(content)
    for command in (["run", str(bad)], ["compare", str(bad), "--controllers", "passthrough"],
                    ["tune", str(bad), "--param", "tof_min=1000:2000:500"]):
        p = cli(*command, cwd=tmp_path)
        assert p.returncode == 2, (command, p.stdout, p.stderr)
        err = p.stderr.strip().splitlines()
        assert len(err) == 1, p.stderr
        assert "Traceback" not in p.stderr
        assert str(bad) in err[0] and field in err[0] and "expected" in err[0]


def test_bad_preset_and_arguments_are_clear(setup, tmp_path: Path) -> None:
    sc, _ = setup
    bad = tmp_path / "bad_preset.toml"
    bad.write_text('controller = "passthrough"\ntof_min = "lots"\n')
    for command in (["run", str(sc), "--controller", str(bad)],
                    ["compare", str(sc), "--controllers", f"{bad}"],
                    ["run", "no_such_scenario"],
                    ["tune", str(sc), "--param", "tof_min=5:1:1"],
                    ["tune", str(sc), "--param", "deadline_fraction=0:0.5:0.5",
                     "--repeatable"],
                    ["run", str(sc), "--duration", "-1"]):
        p = cli(*command, cwd=tmp_path)
        assert p.returncode == 2, (command, p.stderr)
        assert len(p.stderr.strip().splitlines()) == 1 and "Traceback" not in p.stderr


def test_run_writes_summary_and_pictures(setup, tmp_path: Path) -> None:
    sc, pre = setup
    p = cli("run", str(sc), "--controller", str(pre), "--no-progress", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    out = tmp_path / "tipguard-out" / "tiny-pt"
    for name in ("summary.json", "log.npz", "log.csv", "loads.png", "terms.png",
                 "support.png", "commands.png"):
        assert (out / name).is_file(), name
    summary = json.loads((out / "summary.json").read_text())
    assert summary["steps"] == 50 and summary["lifted"] is False
    assert "| wheel" in p.stdout and "task completion" in p.stdout


def test_run_repeatable_keeps_the_preset_it_ran(setup, tmp_path: Path) -> None:
    """``run --repeatable`` with tof_mpc: the preset with the solver's iteration budget
    is written next to the report, and the summary names it."""
    from tipguard.cli.arguments import repeatable_overrides
    from tipguard.control.presets import ITERATION_BUDGET, load_preset

    sc, pre = setup
    out = tmp_path / "rep"
    p = cli("run", str(sc), "--repeatable", "--duration", "0.3", "--no-progress",
            "--out", str(out), cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    used = Path(json.loads((out / "summary.json").read_text())["controller"])
    assert used.parent == out and used.is_file()
    name, cfg = load_preset(used)
    assert name == "tof_mpc"
    assert {k: cfg.preset_values()[k] for k in ITERATION_BUDGET} == dict(ITERATION_BUDGET)
    assert "repeatable: deadline_fraction = 0" in p.stdout
    assert repeatable_overrides("tof_mpc", True) == dict(ITERATION_BUDGET)
    assert repeatable_overrides("tof_mpc", False) == {}
    assert repeatable_overrides(str(pre), True) == {}  # passthrough: no solver


def test_run_video_offscreen(setup, tmp_path: Path) -> None:
    """--video renders offscreen (MUJOCO_GL=egl) into an MP4, or says clearly why not."""
    sc, pre = setup
    p = cli("run", str(sc), "--controller", str(pre), "--no-progress", "--video",
            "--duration", "0.4", "--out", str(tmp_path / "v"), cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    video = tmp_path / "v" / "video.mp4"
    if video.is_file():
        import imageio.v2 as imageio

        frames = imageio.mimread(video)
        assert len(frames) >= 5 and frames[0].shape == (480, 640, 3)
    else:
        assert "video skipped" in p.stdout


def test_compare_table_and_json(setup, tmp_path: Path) -> None:
    sc, pre = setup
    grad = tmp_path / "grad.toml"
    grad.write_text('controller = "tof_gradient"\n')
    js = tmp_path / "c.json"
    p = cli("compare", str(sc), "--controllers", f"{pre},{grad}", "--json", str(js),
            "--workers", "1", "--no-progress", cwd=tmp_path)
    assert p.returncode == 0, p.stdout + p.stderr
    records = json.loads(js.read_text())
    assert [r["controller"] for r in records] == [str(pre), str(grad)]
    for r in records:
        assert set(r) == {"scenario", "controller", "lifted", "tipped", "min_load_n",
                          "completion", "completion_to_lift", "ok_while_lifted_steps",
                          "p99_step_ms"}
        assert r["scenario"] == "tiny" and r["lifted"] is False
    assert "| scenario" in p.stdout


def test_tune_recommends_and_plots_on_dask(setup, tmp_path: Path) -> None:
    """tune over a local Dask cluster (2 workers): 3 margins × (scenario + 1 variant)."""
    sc, _ = setup
    grad = tmp_path / "grad.toml"
    grad.write_text('controller = "tof_gradient"\n')
    out = tmp_path / "tune"
    p = cli("tune", str(sc), "--param", "tof_min=1000:3000:1000", "--controller", str(grad),
            "--engine", "dask", "--workers", "2", "--variants", "1", "--out", str(out),
            "--no-progress", cwd=tmp_path)
    assert p.returncode == 0, p.stdout + p.stderr
    data = json.loads((out / "tune.json").read_text())
    assert [r["tof_min"] for r in data["rows"]] == [1000.0, 2000.0, 3000.0]
    assert all(r["runs"] == 2 for r in data["rows"])
    assert data["recommended"]["tof_min"] == 1000.0
    assert (out / "tradeoff.png").stat().st_size > 0
    assert "recommended tof_min = 1000" in p.stdout


def test_parse_sweep_and_recommend() -> None:
    assert parse_sweep("tof_min=0:1000:250") == ("tof_min", [0.0, 250.0, 500.0, 750.0, 1000.0])
    assert parse_sweep("w=0.1:0.3:0.1")[1] == [0.1, 0.2, 0.3]
    for bad in ("tof_min", "tof_min=1:2", "=1:2:1", "x=a:2:1", "x=1:2:0", "x=3:2:1",
                "x=0:1e6:1"):
        with pytest.raises(ValidationError):
            parse_sweep(bad)
    records = [
        {"m": 1.0, "lifted": True, "tipped": False, "min_load_n": 0.0, "completion": 1.0,
         "p99_step_ms": 1.0},
        {"m": 2.0, "lifted": False, "tipped": False, "min_load_n": 900.0, "completion": 0.9,
         "p99_step_ms": 2.0},
        {"m": 2.0, "lifted": False, "tipped": False, "min_load_n": 700.0, "completion": 0.8,
         "p99_step_ms": 3.0},
        {"m": 3.0, "lifted": False, "tipped": False, "min_load_n": 2000.0, "completion": 0.5,
         "p99_step_ms": 1.0},
    ]
    rows = aggregate([1.0, 2.0, 3.0], records, "m")
    assert rows[1]["runs"] == 2 and rows[1]["min_load_n"] == 700.0
    assert rows[1]["completion"] == pytest.approx(0.85) and rows[1]["p99_step_ms"] == 3.0
    assert recommend(rows, "m")["m"] == 2.0
    assert recommend(rows[:1], "m") is None


def test_a_closed_pipe_ends_quietly(setup, tmp_path: Path) -> None:
    """``tipguard compare ... | head -1``: the reader has gone, so the output cannot be
    written; the command ends with exit code 1 and no traceback."""
    sc, pre = setup
    p = subprocess.Popen([sys.executable, "-m", "tipguard", "compare", str(sc),
                          "--controllers", str(pre), "--workers", "1", "--no-progress"],
                         cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True)
    p.stdout.close()  # before the command has written anything
    err = p.stderr.read()
    assert p.wait(timeout=600) == 1, err
    assert "Traceback" not in err and "BrokenPipe" not in err, err


def test_main_in_process_returns_2_on_config_error(tmp_path: Path, capsys) -> None:
    bad = tmp_path / "x.toml"
    bad.write_text("[scenario]\nname = 'x'\n")
    assert main(["run", str(bad)]) == 2
    assert "scenario.description" in capsys.readouterr().err


def test_embedding_example_runs(setup, tmp_path: Path) -> None:
    _, pre = setup
    p = subprocess.run([sys.executable, str(ROOT / "examples" / "embed_supervisor.py"),
                        "--controller", str(pre), "--duration", "1.0"],
                       capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert "lightest wheel over the run" in p.stdout


@pytest.mark.slow
def test_readme_main_command(tmp_path: Path) -> None:
    """`tipguard run` with no arguments: the default scenario with tof_mpc."""
    p = cli("run", "--no-progress", cwd=tmp_path)
    assert p.returncode == 0, p.stdout + p.stderr
    out = tmp_path / "tipguard-out" / "diagonal_reach_turn-tof_mpc"
    summary = json.loads((out / "summary.json").read_text())
    assert summary["controller"] == "tof_mpc"
    assert (out / "loads.png").is_file()


def test_compare_table_layout() -> None:
    from tipguard.experiments.report import compare_table

    rec = {"scenario": "s", "controller": "passthrough", "lifted": True, "tipped": False,
           "min_load_n": 1823.4, "completion": 0.945, "completion_to_lift": 0.612,
           "p99_step_ms": 2.345}
    table = compare_table([rec, {**rec, "controller": "d", "lifted": None, "tipped": None,
                                 "min_load_n": None, "completion": None,
                                 "completion_to_lift": None, "p99_step_ms": None,
                                 "error": "boom"}])
    lines = table.splitlines()
    assert len(lines) == 4 and len({len(line) for line in lines}) == 1
    assert "| yes " in lines[2] and "1823" in lines[2] and "94.5" in lines[2]
    assert "stop-only ref." in lines[0] and lines[2].count("61.2") == lines[3].count("61.2") == 1
    assert "boom" in lines[3] and "error" in lines[0]


def test_completion_is_reported_against_the_stop_only_reference() -> None:
    """Each controller's mean completion over the scenarios passthrough ran on, against
    the mean of passthrough's completion before its lift-off on the same scenarios."""
    from tipguard.experiments.report import completion_against_reference

    def rec(scenario, controller, completion, to_lift):
        return {"scenario": scenario, "controller": controller, "completion": completion,
                "completion_to_lift": to_lift}

    records = [rec("a", "passthrough", 1.0, 0.50), rec("b", "passthrough", 0.9, 0.70),
               rec("a", "tof_mpc", 0.40, 0.40), rec("b", "tof_mpc", 0.90, 0.90),
               rec("c", "tof_mpc", 0.10, 0.10)]  # no reference for c: left out
    lines = completion_against_reference(records).splitlines()
    assert lines[0].startswith("passthrough: completion 95.0 % against the stop-only "
                               "reference 60.0 % (2 scenarios)")
    assert lines[1].startswith("tof_mpc: completion 65.0 % against") and "60.0 %" in lines[1]
    assert completion_against_reference(records[2:]) == ""
