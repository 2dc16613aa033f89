"""The entry's error policy: one line for what users cause, a traceback for bugs, exit codes."""

import argparse
import signal

import pytest

from softtripod.cli.main import EXIT_CODES, Terminated, _run, main
from softtripod.errors import OutputError


def _args(exc):
    def func(_args):
        raise exc
    return argparse.Namespace(command="simulate", func=func)


@pytest.mark.parametrize("exc, code, line", [
    (OutputError("--out x: is a directory"), 1, "softtripod simulate: error: --out x: is a directory"),
    (PermissionError(13, "Permission denied", "/data/run.csv"), 1,
     "softtripod simulate: error: /data/run.csv: permission denied"),
    (MemoryError(), 1, "softtripod simulate: error: out of memory"),
    (KeyboardInterrupt(), 130, "softtripod simulate: interrupted"),
    (Terminated(), 143, "softtripod simulate: terminated"),
])
def test_what_users_cause_is_one_line_with_its_exit_code(exc, code, line, capsys):
    assert _run(_args(exc)) == code
    assert capsys.readouterr().err == line + "\n"
    assert code in EXIT_CODES


@pytest.mark.parametrize("exc", [ValueError("a bug"), OSError("no file named"), TypeError("bug")])
def test_bugs_keep_their_traceback(exc):
    with pytest.raises(type(exc)):
        _run(_args(exc))


def test_main_restores_the_sigterm_handler(tmp_path, capsys):
    before = signal.getsignal(signal.SIGTERM)
    assert main(["simulate", str(tmp_path / "none.toml"), "--out", str(tmp_path / "o")]) == 1
    assert "none.toml: cannot read: no such file" in capsys.readouterr().err
    assert signal.getsignal(signal.SIGTERM) is before


def test_usage_errors_exit_2(capsys):
    with pytest.raises(SystemExit) as info:
        main(["simulate"])
    assert info.value.code == 2
