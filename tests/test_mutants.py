"""The mutants of ``.ci/mutants.py`` still apply to the code, and name tests that exist; the
script's verdict counts only assertion failures (docs/design.md, "Testing")."""

import importlib.util
import re
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SCRIPT = ROOT / ".ci" / "mutants.py"

pytestmark = pytest.mark.skipif(not SCRIPT.exists(), reason="not a checkout (no .ci/mutants.py)")


@pytest.fixture(scope="module")
def mutants():
    spec = importlib.util.spec_from_file_location("ci_mutants", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module          # dataclasses look their module up there
    try:
        spec.loader.exec_module(module)
        yield module
    finally:
        sys.modules.pop(spec.name, None)


def test_every_mutant_applies_once_and_changes_the_code(mutants):
    assert len(mutants.MUTANTS) >= 15
    assert len({m.name for m in mutants.MUTANTS}) == len(mutants.MUTANTS)
    for m in mutants.MUTANTS:
        text = (ROOT / mutants.PKG / m.path).read_text()
        assert text.count(m.old) == 1, m.name
        assert m.new != m.old, m.name


def test_every_mutant_names_tests_that_exist(mutants):
    for m in mutants.MUTANTS:
        assert m.tests, m.name
        for node in m.tests:
            path, _, name = node.partition("::")
            source = (ROOT / path).read_text()
            if name:
                assert re.search(rf"^\s*def {re.escape(name.split('::')[-1])}\(", source, re.M), \
                    (m.name, node)


def test_only_assertion_failures_count_as_caught(mutants):
    assert mutants._is_assertion("assert 1 == 2")
    assert mutants._is_assertion("AssertionError: \nNot equal to tolerance rtol=1e-07")
    assert mutants._is_assertion("Failed: DID NOT RAISE <class 'ValueError'>")
    assert not mutants._is_assertion("Failed: Timeout >300.0s")
    assert not mutants._is_assertion("TypeError: '<=' not supported between 'float' and 'None'")
    assert not mutants._is_assertion("numba.core.errors.TypingError: Failed in nopython mode")


def test_an_unknown_mutant_is_a_usage_error(mutants, capsys):
    assert mutants.main(["no-such-mutant"]) == 2
    assert "unknown mutant" in capsys.readouterr().err
    assert mutants.main(["--list", "eq9-bu-sign"]) == 0
    assert "estimation/uncertainty.py" in capsys.readouterr().out
