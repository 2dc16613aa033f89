"""The crash-safe CSV log: flushed rows, a cut last line ignored, bad files rejected."""

import sys

import numpy as np
import pytest

from softtripod.errors import DataFileError
from softtripod.hardware.robot_log import LOG_COLUMNS, RobotLog, check_log_path, read_robot_log


def test_round_trip_and_rows_on_disk_before_close(tmp_path):
    path = tmp_path / "log.csv"
    log = RobotLog(path).open()
    for k in range(5):
        log.write(k, "control", 0.01 * k, 100 + k, P=[1, 2, 3], ref=[1, 2, 4], u_cmd=[0.1, 0.2, 0.3],
                  u_sent=[0.1, 0.2, 0.3], u_applied=[0, 0, 0], error_mm=1.0, compute_us=12.5,
                  period_ms=10.0)
        assert len(read_robot_log(path)["t_s"]) == k + 1   # flushed, not yet closed
    log.write(4, "loss", 0.06, -1)
    log.close()
    data = read_robot_log(path)
    assert list(data) == LOG_COLUMNS
    assert data["frame"].tolist() == [100, 101, 102, 103, 104, -1]
    assert data["event"].tolist() == ["control"] * 5 + ["loss"]
    assert np.isnan(data["P_x_mm"][-1]) and data["ref_z_mm"][0] == 4.0


def test_a_cut_last_line_is_ignored(tmp_path):
    path = tmp_path / "log.csv"
    with RobotLog(path) as log:
        log.write(0, "control", 0.0, 1)
        log.write(1, "control", 0.01, 2)
    text = path.read_text()
    path.write_text(text[:-25])
    assert read_robot_log(path)["cycle"].tolist() == [0]


def test_bad_files(tmp_path):
    with pytest.raises(DataFileError, match="cannot read"):
        read_robot_log(tmp_path / "missing.csv")
    bad = tmp_path / "bad.csv"
    bad.write_text("a,b\n1,2\n")
    with pytest.raises(DataFileError, match="not a softtripod robot log"):
        read_robot_log(bad)


def test_an_uncreatable_log_is_a_clear_error(tmp_path):
    (tmp_path / "file.txt").write_text("x")
    with pytest.raises(DataFileError, match="cannot create the log"):
        RobotLog(tmp_path / "file.txt" / "log.csv").open()
    log = RobotLog(tmp_path / "missing-dir" / "log.csv").open()  # missing directories are made
    log.close()
    assert (tmp_path / "missing-dir" / "log.csv").read_text().startswith("# softtripod")


def test_check_log_path_refuses_without_touching_anything(tmp_path):
    (tmp_path / "file.txt").write_text("x")
    with pytest.raises(DataFileError, match="file.txt is not a directory"):
        check_log_path(tmp_path / "file.txt" / "sub" / "log.csv")
    with pytest.raises(DataFileError, match="not a regular file"):
        check_log_path(tmp_path)
    assert check_log_path(tmp_path / "a" / "b" / "log.csv") == tmp_path / "a" / "b" / "log.csv"
    assert check_log_path(tmp_path / "file.txt") == tmp_path / "file.txt"
    assert [p.name for p in tmp_path.iterdir()] == ["file.txt"]  # nothing made
    assert (tmp_path / "file.txt").read_text() == "x"             # nothing truncated


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="needs Linux's /proc")
def test_check_log_path_refuses_an_unwritable_directory():
    # /proc takes no new files, whoever runs the test (chmod does not stop root)
    with pytest.raises(DataFileError, match="/proc is not writable"):
        check_log_path("/proc/softtripod-logs/log.csv")
