import json

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from softtripod.cli.main import main
from softtripod.identification import named_excitation, write_log
from softtripod.model import NominalModel

TRUE = NominalModel(A_v=-3.0 * np.eye(3), A_p=-150.0 * np.eye(3) + 4.0 * np.eye(3, k=-1),
                    B=np.array([[180.0, 40.0, 0.0], [20.0, 200.0, -30.0], [-30.0, 50.0, 210.0]]))


@pytest.fixture(scope="module")
def log_path(tmp_path_factory):
    signal = named_excitation("paper-fast")
    t = np.arange(0.0, 10.0, 1.0 / 120.0)
    sol = solve_ivp(lambda s, x: np.r_[x[3:], TRUE.acceleration(x[:3], x[3:], signal.evaluate(s))],
                    (0.0, t[-1]), np.zeros(6), t_eval=t, rtol=1e-10, atol=1e-10)
    path = tmp_path_factory.mktemp("logs") / "excitation.csv"
    write_log(path, t, sol.y[:3].T, signal.evaluate(t))
    return path


def test_identify_writes_a_loadable_model_and_report(tmp_path, log_path, capsys):
    out = tmp_path / "model.toml"
    report = tmp_path / "fit.json"
    code = main(["identify", str(log_path), "--out", str(out), "--method", "savgol", "--json", str(report)])
    assert code == 0
    model = NominalModel.load(out)
    np.testing.assert_allclose(model.B, TRUE.B, rtol=0.1, atol=10.0)
    text = capsys.readouterr().out
    assert "held-out R^2" in text and "paper" in text
    data = json.loads(report.read_text())
    assert min(data["fit"]["r2_test"]) > 0.99
    assert max(data["comparison"]["paper"]["r2_record"]) < 0.5


def test_identify_takes_differentiator_options_from_toml(tmp_path, log_path):
    opts = tmp_path / "d.toml"
    opts.write_text("[differentiator]\nwindow_s = 0.05\npolyorder = 4\n")
    out = tmp_path / "model.toml"
    assert main(["identify", str(log_path), "--out", str(out), "--method", "savgol",
                 "--differentiator", str(opts)]) == 0
    assert out.exists()


def test_identify_scores_other_models_on_the_record(tmp_path, log_path, capsys):
    other = tmp_path / "true.toml"
    NominalModel(A_v=TRUE.A_v, A_p=TRUE.A_p, B=TRUE.B, name="true-model").save(other)
    report = tmp_path / "fit.json"
    assert main(["identify", str(log_path), "--out", str(tmp_path / "m.toml"), "--method", "savgol",
                 "--compare", str(other), "--json", str(report)]) == 0
    comparison = json.loads(report.read_text())["comparison"]
    assert set(comparison) == {"identified", "paper", "true-model"}
    assert min(comparison["true-model"]["r2_record"]) > 0.99
    assert "true-model" in capsys.readouterr().out


def test_errors_are_one_line_and_exit_1(tmp_path, log_path, capsys):
    bad = tmp_path / "bad.csv"
    bad.write_text("t,x,y,z\n0,1,2,3\n")
    assert main(["identify", str(bad), "--out", str(tmp_path / "m.toml")]) == 1
    err = capsys.readouterr().err
    assert "error:" in err and "no input" in err and len(err.strip().splitlines()) == 1
    assert main(["identify", str(log_path), "--out", str(tmp_path / "m.toml"), "--method", "savgol",
                 "--holdout", "2"]) == 1
    assert "holdout_fraction" in capsys.readouterr().err
    opts = tmp_path / "d.toml"
    opts.write_text("[other]\n")
    assert main(["identify", str(log_path), "--out", str(tmp_path / "m.toml"),
                 "--differentiator", str(opts)]) == 1
    assert "[differentiator]" in capsys.readouterr().err
    assert not (tmp_path / "m.toml").exists()


@pytest.mark.parametrize("table, needle", [
    ('order = "two"', "'differentiator.order' must be 2 (identification needs P''); got 'two'"),
    ("order = 3", "'differentiator.order' must be 2"),
    ('method = "fast"', "'differentiator.method' must be one of homd, high-gain, hosm, savgol; got 'fast'"),
    ("epsilon = 0.02\nalhpa = 0.9", "alhpa"),
])
def test_every_key_of_the_differentiator_file_is_checked(table, needle, tmp_path, log_path, capsys):
    opts = tmp_path / "d.toml"
    opts.write_text(f"[differentiator]\n{table}\n")
    out = tmp_path / "m.toml"
    assert main(["identify", str(log_path), "--out", str(out), "--differentiator", str(opts)]) == 1
    err = capsys.readouterr().err
    assert needle in err and "d.toml" in err and len(err.strip().splitlines()) == 1, err
    assert not out.exists()


def test_the_file_sets_the_method_and_a_conflicting_method_is_refused(tmp_path, log_path, capsys):
    opts = tmp_path / "d.toml"
    opts.write_text('[differentiator]\nmethod = "savgol"\norder = 2\nwindow_s = 0.05\n')
    out, report = tmp_path / "m.toml", tmp_path / "fit.json"
    assert main(["identify", str(log_path), "--out", str(out), "--differentiator", str(opts),
                 "--method", "homd"]) == 1
    err = capsys.readouterr().err
    assert "--method homd conflicts with differentiator.method = 'savgol' in" in err
    assert len(err.strip().splitlines()) == 1 and not out.exists()
    assert main(["identify", str(log_path), "--out", str(out), "--differentiator", str(opts),
                 "--json", str(report)]) == 0
    assert json.loads(report.read_text())["fit"]["method"] == "savgol"
    assert main(["identify", str(log_path), "--out", str(out), "--differentiator", str(opts),
                 "--method", "savgol"]) == 0          # the same method twice is no conflict


def test_numbers_in_messages_are_plain(tmp_path, capsys):
    rows = "\n".join(f"{t},1,2,3,0,0,0" for t in [0.0, 0.1, 0.1] + [0.2 + 0.1 * k for k in range(12)])
    bad = tmp_path / "dup.csv"
    bad.write_text("t,P_x,P_y,P_z,u_1,u_2,u_3\n" + rows + "\n")
    assert main(["identify", str(bad), "--out", str(tmp_path / "m.toml")]) == 1
    err = capsys.readouterr().err
    assert "time must increase strictly; got 0.1 after 0.1" in err and "np." not in err, err
