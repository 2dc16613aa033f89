"""Every public function and method of the FEM core documents each of its parameters."""

import importlib
import inspect

import pytest

pytestmark = pytest.mark.docs_check

MODULES = [importlib.import_module(f"softtripod.fem.{name}")
           for name in ("mesh", "materials", "model", "integrators", "linearize")]


def public_callables():
    for module in MODULES:
        for name in module.__all__:
            obj = getattr(module, name)
            if inspect.isclass(obj):
                yield f"{module.__name__}.{name}", obj
                for attr, member in vars(obj).items():
                    if callable(member) and not attr.startswith("_"):
                        yield f"{module.__name__}.{name}.{attr}", member
            elif callable(obj):
                yield f"{module.__name__}.{name}", obj


@pytest.mark.parametrize("name, obj", list(public_callables()),
                         ids=lambda v: v if isinstance(v, str) else "")
def test_parameters_are_documented(name, obj):
    doc = inspect.getdoc(obj) or ""
    assert doc, f"{name} has no docstring"
    target = obj.__init__ if inspect.isclass(obj) and "__init__" in vars(obj) else obj
    try:
        params = inspect.signature(target).parameters
    except (TypeError, ValueError):
        return
    missing = [p for p in params if p not in ("self", "cls") and p not in doc]
    assert not missing, f"{name} does not document {missing}"
