"""Cache entries that heal: a truncated, incomplete or altered .npz is discarded with one warning
line and rebuilt by its caller; an older entry without a hash is adopted."""

import logging

import numpy as np
import pytest

from softtripod._npz_cache import content_hash, load_npz, save_npz


@pytest.fixture
def entry(tmp_path, rng):
    path = tmp_path / "entry.npz"
    arrays = {"x": rng.normal(size=(50, 3)), "names": np.array(["a", "bc"])}
    save_npz(path, **arrays)
    return path, arrays


def test_round_trip_with_its_hash(entry):
    path, arrays = entry
    back = load_npz(path, "test entry", required=("x", "names"))
    np.testing.assert_array_equal(back["x"], arrays["x"])
    assert list(back["names"]) == ["a", "bc"] and "_sha256" not in back
    assert content_hash(back) == content_hash(arrays)
    assert load_npz(path.with_name("none.npz"), "test entry") is None


def _warnings(caplog):
    return [r.getMessage() for r in caplog.records if r.name == "softtripod.cache"]


def test_a_truncated_entry_is_discarded_with_one_line(entry, caplog):
    path, _ = entry
    path.write_bytes(path.read_bytes()[:200])
    with caplog.at_level(logging.WARNING):
        assert load_npz(path, "test entry") is None
    (line,) = _warnings(caplog)
    assert "\n" not in line and str(path) in line and "BadZipFile" in line and "rebuilding" in line
    assert not path.exists()


def test_altered_or_incomplete_entries_are_discarded(entry, caplog):
    path, arrays = entry
    with np.load(path) as data:
        stored = {k: np.array(data[k]) for k in data.files}
    stored["x"] = stored["x"] * 1.001              # altered weights, the old hash kept
    np.savez(path, **stored)
    with caplog.at_level(logging.WARNING):
        assert load_npz(path, "test entry") is None
    assert "content hash does not match" in _warnings(caplog)[-1]
    save_npz(path, **arrays)
    with caplog.at_level(logging.WARNING):
        assert load_npz(path, "test entry", required=("x", "weights")) is None
    assert "no 'weights'" in _warnings(caplog)[-1]


def test_an_entry_of_an_older_version_is_adopted_with_a_hash(tmp_path, rng, caplog):
    path = tmp_path / "old.npz"
    np.savez(path, x=rng.normal(size=4))
    with caplog.at_level(logging.WARNING):
        assert load_npz(path, "test entry")["x"].shape == (4,)
    assert not _warnings(caplog)
    with np.load(path) as data:
        assert "_sha256" in data.files
