"""``softtripod differentiate``: CSV in, estimates out, one-line errors on bad files."""

import re

import numpy as np
import pytest

from softtripod.cli.differentiate import read_signal_csv
from softtripod.cli.main import main
from softtripod.estimation import LevantDifferentiator, differentiate


def _write(path, text):
    path.write_text(text)
    return path


@pytest.fixture
def signal_csv(tmp_path, rng):
    t = np.cumsum(np.r_[0.0, rng.uniform(0.006, 0.011, 1200)])  # jittery ~120 Hz
    rows = np.column_stack([t, 20 * np.sin(0.4 * np.pi * t), 5 + t ** 2])
    path = tmp_path / "in.csv"
    with open(path, "w") as fh:
        fh.write("t,x,y\n")
        np.savetxt(fh, rows, delimiter=",", fmt="%.17g")
    return path, rows


def test_writes_every_derivative_per_channel_and_matches_the_library(signal_csv, tmp_path):
    path, rows = signal_csv
    out = tmp_path / "out.csv"
    code = main(["differentiate", str(path), "--out", str(out), "--method", "hosm",
                 "--scheme", "taylor", "--order", "2", "--L", "50"])
    assert code == 0
    header = out.read_text().splitlines()[0]
    assert header == "t,x,x_d1,x_d2,y,y_d1,y_d2"
    table = np.loadtxt(out, delimiter=",", skiprows=1)
    assert table.shape == (rows.shape[0], 7)
    np.testing.assert_array_equal(table[:, 0], rows[:, 0])
    want = differentiate(LevantDifferentiator(order=2, L=50.0, scheme="taylor", dt=0.01),
                         rows[:, 1:], rows[:, 0])
    np.testing.assert_allclose(table[:, 1:4], want[:, :, 0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(table[:, 4:7], want[:, :, 1], rtol=0, atol=1e-12)
    # first row: the first sample, derivatives zero; later rows track the truth
    np.testing.assert_array_equal(table[0, [2, 3, 5, 6]], 0.0)
    late = rows[:, 0] > 6.0
    np.testing.assert_allclose(table[late, 5], 2 * rows[late, 0], atol=0.05)


def test_no_look_ahead(signal_csv, tmp_path):
    # changing the samples after row k must not change the estimates up to row k
    path, rows = signal_csv
    changed = rows.copy()
    changed[600:, 1:] += 100.0
    other = tmp_path / "changed.csv"
    with open(other, "w") as fh:
        fh.write("t,x,y\n")
        np.savetxt(fh, changed, delimiter=",", fmt="%.17g")
    outs = []
    for src, name in ((path, "a.csv"), (other, "b.csv")):
        assert main(["differentiate", str(src), "--out", str(tmp_path / name), "--scheme",
                     "implicit", "--L", "50"]) == 0
        outs.append(np.loadtxt(tmp_path / name, delimiter=",", skiprows=1))
    np.testing.assert_array_equal(outs[0][:600], outs[1][:600])
    assert np.all(outs[0][600, [1, 4]] != outs[1][600, [1, 4]])  # implicit uses the sample at t


@pytest.mark.parametrize("method,extra", [
    ("high-gain", ["--epsilon", "0.05"]),
    ("homd", ["--alpha", "0.85", "--epsilon", "0.05", "--scale", "2"]),
    ("hosm", ["--L", "40", "--lambdas", "3", "4.16", "3.06", "1.1"]),
])
def test_every_method_runs(method, extra, signal_csv, tmp_path):
    path, rows = signal_csv
    out = tmp_path / "o.csv"
    order = "3" if "--lambdas" in extra else "1"
    assert main(["differentiate", str(path), "--out", str(out), "--method", method,
                 "--order", order] + extra) == 0
    assert np.loadtxt(out, delimiter=",", skiprows=1).shape[1] == 1 + 2 * (int(order) + 1)


@pytest.mark.parametrize("text,match", [
    ("1,2\n3,4\n", r"line 1: missing header"),
    ("t,x\n0,1\n0.1,abc\n", r"line 3: non-numeric cell 'abc' in column 'x'"),
    ("t,x\n0,1\n0.1,2\n0.1,3\n", r"line 4: time 0.1 is not after the previous row's 0.1"),
    ("t,x\n0,1\n0.2,2\n0.1,3\n", r"line 4: time 0.1 is not after"),
    ("t,x\n0,1\n0.1,nan\n", r"line 3: 'nan' in column 'x' \(values must be finite\)"),
    ("t,x\n0,1\n0.1\n", r"line 3: 1 cells, expected 2"),
    ("time,x\n0,1\n", r"line 1: the header must start with 't'"),
    ("t,x,x\n0,1,2\n", r"distinct"),
    ("t,x\n", r"no data rows"),
    ("", r"empty file"),
    ("t,x\n0,1\n", r"1 data row; at least 2 rows \(two sample times\) are needed"),
])
def test_bad_files_get_a_one_line_error_naming_the_line(text, match, tmp_path, capsys):
    path = _write(tmp_path / "bad.csv", text)
    out = tmp_path / "out.csv"
    assert main(["differentiate", str(path), "--out", str(out), "--L", "1"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("softtripod differentiate: error: ")
    assert "bad.csv" in err

    assert re.search(match, err), err
    assert not out.exists()


def test_missing_file_and_bad_options(tmp_path, capsys, signal_csv):
    assert main(["differentiate", str(tmp_path / "nope.csv"), "--out", str(tmp_path / "o.csv"),
                 "--L", "1"]) == 1
    assert "cannot read" in capsys.readouterr().err
    path, _ = signal_csv
    assert main(["differentiate", str(path), "--out", str(tmp_path / "o.csv"), "--method",
                 "homd", "--alpha", "0.9"]) == 1
    assert "method 'homd' needs 'epsilon'" in capsys.readouterr().err
    assert main(["differentiate", str(path), "--out", str(tmp_path / "o.csv"), "--alpha",
                 "0.9", "--L", "1"]) == 1
    assert "'alpha' is not a parameter of method 'hosm'" in capsys.readouterr().err


def test_reader_keeps_uneven_times(signal_csv):
    path, rows = signal_csv
    names, t, Y = read_signal_csv(path)
    assert names == ["x", "y"]
    np.testing.assert_array_equal(t, rows[:, 0])
    np.testing.assert_array_equal(Y, rows[:, 1:])


def test_initial_derivatives_shared_or_per_channel(signal_csv, tmp_path, capsys):
    path, rows = signal_csv
    out = tmp_path / "o.csv"
    assert main(["differentiate", str(path), "--out", str(out), "--L", "50",
                 "--initial-derivatives", "25.1", "0"]) == 0
    first = np.loadtxt(out, delimiter=",", skiprows=1)[0]
    np.testing.assert_array_equal(first[[2, 3, 5, 6]], [25.1, 0.0, 25.1, 0.0])
    assert main(["differentiate", str(path), "--out", str(out), "--L", "50",
                 "--initial-derivatives", "25.1", "0", "0", "2"]) == 0
    first = np.loadtxt(out, delimiter=",", skiprows=1)[0]
    np.testing.assert_array_equal(first[[2, 3, 5, 6]], [25.1, 0.0, 0.0, 2.0])
    assert main(["differentiate", str(path), "--out", str(out), "--L", "50",
                 "--initial-derivatives", "1", "2", "3"]) == 1
    assert "needs 2 numbers (one per derivative) or 4" in capsys.readouterr().err
