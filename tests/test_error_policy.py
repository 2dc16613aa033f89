"""The error policy: every error softtripod raises on purpose is a SofttripodError.

The check parses every module under ``src/softtripod`` and fails on a ``raise`` of a built-in
exception class (``raise ValueError(...)``, ``raise TypeError``, ``raise RuntimeError(...)``, ...):
such errors must use a class of :mod:`softtripod.errors`, which also derives from the built-in, so
``except ValueError`` keeps working for callers.
"""

import ast
import builtins
import inspect
from pathlib import Path

import pytest

import softtripod
from softtripod import errors

SRC = Path(softtripod.__file__).resolve().parent

BUILTIN_EXCEPTIONS = frozenset(
    name for name, value in vars(builtins).items()
    if isinstance(value, type) and issubclass(value, BaseException))



def bare_raises(tree: ast.AST) -> list[tuple[int, str]]:
    """(line, class name) of every ``raise`` of a built-in exception in ``tree``.

    A module-level ``__getattr__`` must raise AttributeError (the import protocol asks for it), so
    raises inside a function of that name are allowed.
    """
    found = []

    def visit(node: ast.AST, in_getattr: bool) -> None:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            in_getattr = node.name == "__getattr__"
        if isinstance(node, ast.Raise) and node.exc is not None:
            target = node.exc.func if isinstance(node.exc, ast.Call) else node.exc
            if isinstance(target, ast.Name) and target.id in BUILTIN_EXCEPTIONS:
                if not (in_getattr and target.id == "AttributeError"):
                    found.append((node.lineno, target.id))
        for child in ast.iter_child_nodes(node):
            visit(child, in_getattr)

    visit(tree, False)
    return found


def test_the_checker_finds_bare_raises_and_allows_getattr():
    code = ("def f(x):\n    if x:\n        raise ValueError('bad')\n    raise TypeError\n"
            "def g():\n    raise ConfigError('ok')\n"
            "def __getattr__(name):\n    raise AttributeError(name)\n"
            "def h():\n    try:\n        pass\n    except OSError:\n        raise\n")
    assert bare_raises(ast.parse(code)) == [(3, "ValueError"), (4, "TypeError")]


def test_no_bare_builtin_raise_in_src():
    modules = sorted(SRC.rglob("*.py"))
    assert len(modules) > 50  # the package, not an empty folder
    offenders = []
    for path in modules:
        relative = path.relative_to(SRC).as_posix()
        for line, name in bare_raises(ast.parse(path.read_text(encoding="utf-8"))):
            offenders.append(f"src/softtripod/{relative}:{line}: raise {name}")
    assert not offenders, "raise a softtripod.errors class instead:\n" + "\n".join(offenders)


@pytest.mark.docs_check
@pytest.mark.parametrize("name", errors.__all__)
def test_every_error_class_is_a_softtripod_error(name):
    cls = getattr(errors, name)
    assert inspect.isclass(cls) and issubclass(cls, errors.SofttripodError)
    if cls is not errors.SofttripodError:
        # and a built-in a caller would catch (ValueError, TypeError, OSError, ...)
        assert any(base.__module__ == "builtins" and base is not Exception
                   for base in cls.__mro__[1:])
