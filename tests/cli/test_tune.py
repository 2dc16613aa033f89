from softtripod.cli.main import main
from softtripod.config import dumps_toml
from softtripod.tuned import load_tuned

STEP = """name = "step"
[model]
source = "synthetic"
[plant]
kind = "nominal"
internal_dt_s = 0.001
[sensor]
rate_hz = 120.0
noise_mm = 0.05
[controller]
kind = "proposed"
[reference]
kind = "step"
relative = true
steps = [{ time_s = 0.1, point_mm = [0.0, 3.0, 0.0] }]
[run]
duration_s = 0.8
u0_rad = [0.2, 0.2, 0.2]
"""
CONTROLLERS = {"controllers": {"pid": {"kind": "pid", "settling_time_s": 0.9},
                               "adrc": {"kind": "adrc", "settling_time_s": 0.9}}}


def test_tune_writes_loadable_tables(tmp_path, capsys):
    (tmp_path / "step.toml").write_text(STEP)
    (tmp_path / "start.toml").write_text(dumps_toml(CONTROLLERS))
    out = tmp_path / "tuned.toml"
    code = main(["tune", str(tmp_path / "step.toml"), "--from", str(tmp_path / "start.toml"),
                 "--controllers", "pid", "--budget", "2", "--jobs", "1", "--no-progress",
                 "--out", str(out)])
    assert code == 0
    tables = load_tuned(out)
    assert set(tables) == {"pid"} and tables["pid"]["kind"] == "pid"
    text = capsys.readouterr().out
    assert "pid: cost" in text and str(out) in text


def test_tune_errors_are_one_line(tmp_path, capsys):
    (tmp_path / "step.toml").write_text(STEP)
    (tmp_path / "start.toml").write_text(dumps_toml(CONTROLLERS))
    args = ["tune", str(tmp_path / "step.toml"), "--from", str(tmp_path / "start.toml"),
            "--out", str(tmp_path / "t.toml"), "--no-progress", "--jobs", "1"]
    assert main(args + ["--controllers", "lqr"]) == 1
    assert "has no [controllers.lqr] (it has pid, adrc)" in capsys.readouterr().err
    assert main(args + ["--budget", "1"]) == 1
    assert "'budget' parameter of tune_controllers must be an integer >= 2" in capsys.readouterr().err
    assert main(args + ["--seeds", "3"]) == 1
    assert ">= 2 distinct" in capsys.readouterr().err
    assert not (tmp_path / "t.toml").exists()


def test_tune_on_a_local_cluster_gives_the_in_process_tables(tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    script = Path(sys.executable).with_name("softtripod")   # the command as a user runs it
    cli = [str(script)] if script.exists() else [sys.executable, "-m", "softtripod.cli.main"]
    (tmp_path / "step.toml").write_text(STEP)
    (tmp_path / "start.toml").write_text(dumps_toml(CONTROLLERS))
    outs = {}
    for jobs in ("1", "2"):
        outs[jobs] = tmp_path / f"tuned{jobs}.toml"
        subprocess.run([*cli, "tune", "step.toml", "--from",
                        "start.toml", "--controllers", "pid", "adrc", "--budget", "2", "--jobs",
                        jobs, "--no-progress", "--out", outs[jobs].name],
                       cwd=tmp_path, check=True, timeout=240, capture_output=True)
    assert load_tuned(outs["1"]) == load_tuned(outs["2"])
