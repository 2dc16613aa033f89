"""softtripod._io: text reading with one-line reasons, atomic writes, output-path checks."""

import builtins
import io
import os

import pytest

from softtripod._io import (atomic_path, atomic_write, check_output_dir, check_output_file,
                            read_text)
from softtripod.config import load_toml, save_toml
from softtripod.errors import ConfigError, DataFileError, OutputError


def _only(directory):
    return sorted(p.name for p in directory.iterdir())


@pytest.mark.parametrize("content, reason", [
    (None, "is a directory"),
    (bytes(range(256)), "binary file, not text (NUL byte at offset 0)"),
    ("caf\u00e9 = 1\n".encode("latin-1"), "not a UTF-8 text file (byte 0xe9 at offset 3)"),
])
def test_read_text_gives_one_reason_naming_the_file(tmp_path, content, reason):
    path = tmp_path / "in.toml"
    if content is None:
        path.mkdir()
    else:
        path.write_bytes(content)
    with pytest.raises(DataFileError) as info:
        read_text(path, DataFileError)
    assert str(info.value) == f"{path}: cannot read: {reason}"


def test_read_text_missing_file_and_byte_order_mark(tmp_path):
    with pytest.raises(ConfigError, match=r"nope.csv: cannot read: no such file$"):
        read_text(tmp_path / "nope.csv", ConfigError)
    path = tmp_path / "bom.csv"
    path.write_bytes(b"\xef\xbb\xbft,x\n")
    assert read_text(path, ConfigError) == "t,x\n"


def test_unreadable_file_simulated_with_a_patched_open(tmp_path, monkeypatch):
    # chmod 000 does not stop root from reading, so the refusal is simulated here (the
    # subprocess test with a real chmod skips as root).
    path = tmp_path / "secret.toml"
    path.write_text("a = 1\n")
    real_open = builtins.open

    def refusing_open(file, *args, **kwargs):
        if str(file) == str(path):
            raise PermissionError(13, "Permission denied", str(file))
        return real_open(file, *args, **kwargs)

    monkeypatch.setattr(builtins, "open", refusing_open)
    monkeypatch.setattr(io, "open", refusing_open)
    with pytest.raises(ConfigError) as info:
        load_toml(path)
    assert str(info.value) == f"{path}: cannot read: permission denied"


def test_atomic_write_replaces_only_when_complete(tmp_path):
    out = tmp_path / "out.csv"
    out.write_bytes(b"old")
    with pytest.raises(RuntimeError):
        with atomic_write(out) as fh:
            fh.write("half")
            raise RuntimeError("a failure mid-write")
    assert out.read_bytes() == b"old" and _only(tmp_path) == ["out.csv"]
    with atomic_write(out) as fh:
        fh.write("new\n")
    assert out.read_text() == "new\n" and _only(tmp_path) == ["out.csv"]
    # the new file gets the umask's permissions, as a plain open() would
    umask = os.umask(0)
    os.umask(umask)
    assert out.stat().st_mode & 0o777 == 0o666 & ~umask


def test_atomic_path_removes_the_temporary_file_on_keyboard_interrupt(tmp_path):
    out = tmp_path / "fig.png"
    out.write_bytes(b"picture")
    with pytest.raises(KeyboardInterrupt):
        with atomic_path(out) as tmp:
            assert tmp.parent == tmp_path and tmp.suffix == ".png"
            tmp.write_bytes(b"partial")
            raise KeyboardInterrupt
    assert out.read_bytes() == b"picture" and _only(tmp_path) == ["fig.png"]


def test_atomic_path_turns_os_errors_into_output_error(tmp_path):
    with pytest.raises(OutputError, match=r"missing/out.csv: cannot write: no such file"):
        with atomic_write(tmp_path / "missing" / "out.csv") as fh:
            fh.write("x")


def test_save_toml_keeps_the_old_file_when_a_value_cannot_be_written(tmp_path):
    out = tmp_path / "m.toml"
    out.write_text("a = 1\n")
    with pytest.raises(ConfigError, match="cannot be written to TOML"):
        save_toml({"a": float("nan")}, out)
    assert out.read_text() == "a = 1\n" and _only(tmp_path) == ["m.toml"]


def test_output_checks(tmp_path):
    regular = tmp_path / "file"
    regular.write_text("")
    with pytest.raises(OutputError, match=r"^--out .*/nowhere/m.toml: directory .*/nowhere does not exist$"):
        check_output_file(tmp_path / "nowhere" / "m.toml")
    with pytest.raises(OutputError, match=r"^--json .*file/r.json: .*file is not a directory$"):
        check_output_file(regular / "r.json", "--json")
    with pytest.raises(OutputError, match=r"is a directory$"):
        check_output_file(tmp_path)
    with pytest.raises(OutputError, match=r"file/a/b: .*file is not a directory$"):
        check_output_dir(regular / "a" / "b")
    with pytest.raises(OutputError, match=r"is not a directory$"):
        check_output_dir(regular)
    assert check_output_file(tmp_path / "new" / "x.png", create_parent=True) == tmp_path / "new" / "x.png"
    assert check_output_dir(tmp_path / "a" / "b") == tmp_path / "a" / "b"
    assert _only(tmp_path) == ["file"]          # checking writes nothing
