"""``softtripod simulate``: writes log.csv, metrics.json and the PNGs; bad scenarios exit 1."""

import json

from softtripod import scenarios
from softtripod.cli.main import main
from softtripod.simulation.record import RunResult

STEP = scenarios.path("examples/step_y.toml")


def test_simulate_writes_the_three_outputs(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["simulate", str(STEP), "--out", str(out), "--duration", "0.8"]) == 0
    assert {p.name for p in out.iterdir()} >= {"log.csv", "metrics.json", "position.png",
                                                "error.png", "inputs.png", "d_hat.png"}
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["scenario"] == "step_y" and "settling_time_s" in metrics["metrics"]
    assert metrics["run"]["duration_s"] == 0.8
    log = RunResult.from_csv(out / "log.csv")
    assert len(log) > 80 and log.t[-1] <= 0.8
    assert (out / "position.png").read_bytes()[:4] == b"\x89PNG"
    assert "step_y" in capsys.readouterr().out


def test_bad_scenario_exits_1_naming_the_key(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text(STEP.read_text().replace("noise_mm = 0.02", "noise_mm = -1.0"))
    assert main(["simulate", str(bad), "--out", str(tmp_path / "o")]) == 1
    err = capsys.readouterr().err
    assert "sensor" in err and "noise_mm" in err and len(err.strip().splitlines()) == 1
