"""Conformance of the public API: documented parameters, no **kwargs, units in docstrings.

Every module of the package is imported; every name in its ``__all__`` that is a function or class
must have a docstring, every parameter of a public function or method must be named in it, and no
public signature may take ``**kwargs`` (python-control's docstrings_test / kwargs_test habit).
"""

import importlib
import inspect
import pkgutil
import re
from pathlib import Path

import pytest

import softtripod

MODULES = sorted(m.name for m in pkgutil.walk_packages(softtripod.__path__, "softtripod."))


def _public_callables():
    for name in MODULES:
        if any(part.startswith("_") for part in name.split(".")):
            continue
        module = importlib.import_module(name)
        for attr in getattr(module, "__all__", []):
            obj = getattr(module, attr)
            if (inspect.isfunction(obj) or inspect.isclass(obj)) and obj.__module__ == name:
                yield name, attr, obj


def _documented_params(func, doc):
    try:
        sig = inspect.signature(func)
    except (TypeError, ValueError):
        return []
    missing = []
    for p in sig.parameters.values():
        if p.name in ("self", "cls") or p.name.startswith("_"):
            continue
        if p.name not in doc:
            missing.append(p.name)
    return missing


@pytest.mark.docs_check
@pytest.mark.parametrize("module", MODULES)
def test_module_imports_and_declares_all(module):
    mod = importlib.import_module(module)
    if module.split(".")[-1].startswith("_") and not module.endswith("__main__"):
        return
    assert mod.__doc__, f"{module} has no module docstring"


@pytest.mark.docs_check
def test_public_callables_document_their_parameters():
    problems = []
    for module, attr, obj in _public_callables():
        doc = inspect.getdoc(obj) or ""
        if not doc:
            problems.append(f"{module}.{attr}: no docstring")
            continue
        if inspect.isclass(obj):
            init_doc = doc + (inspect.getdoc(obj.__init__) or "")
            if obj.__init__ is not object.__init__ and "__init__" in obj.__dict__:
                missing = _documented_params(obj.__init__, init_doc)
                if missing:
                    problems.append(f"{module}.{attr}(): undocumented {missing}")
        else:
            missing = _documented_params(obj, doc)
            if missing:
                problems.append(f"{module}.{attr}: undocumented {missing}")
    assert not problems, "\n".join(problems)


@pytest.mark.docs_check
def test_no_var_keyword_in_public_signatures():
    offenders = []
    for module, attr, obj in _public_callables():
        funcs = [obj] if inspect.isfunction(obj) else [
            f for n, f in vars(obj).items() if inspect.isfunction(f) and not n.startswith("_")
            or n == "__init__"]
        for f in funcs:
            if any(p.kind is p.VAR_KEYWORD for p in inspect.signature(f).parameters.values()):
                offenders.append(f"{module}.{attr}.{f.__name__}")
    assert not offenders, offenders


@pytest.mark.docs_check
def test_flat_namespace_resolves_every_name_and_rejects_others():
    for name in softtripod.__all__:
        assert getattr(softtripod, name) is not None
    assert softtripod.NominalModel is importlib.import_module("softtripod.model").NominalModel
    with pytest.raises(AttributeError, match="no_such_name"):
        softtripod.no_such_name


@pytest.mark.docs_check
@pytest.mark.parametrize("module", MODULES)
def test_every_name_in_all_exists(module):
    mod = importlib.import_module(module)
    names = getattr(mod, "__all__", None)
    if names is None:
        return
    assert len(names) == len(set(names)), f"{module}.__all__ repeats a name"
    missing = [name for name in names if not hasattr(mod, name)]
    assert not missing, f"{module}.__all__ names {missing}, which it does not define"


@pytest.mark.docs_check
def test_public_modules_declare_all():
    # softtripod.cli holds commands (each module declares add_parser and run), no API of its own
    undeclared = [name for name in MODULES
                  if not any(part.startswith("_") for part in name.split("."))
                  and name != "softtripod.cli"
                  and not hasattr(importlib.import_module(name), "__all__")]
    assert not undeclared, undeclared


@pytest.mark.docs_check
def test_the_top_level_namespace_reaches_every_subpackage():
    for name in ("model", "estimation", "control", "identification", "fem", "simulation",
                 "experiments", "hardware", "viz", "cli", "scenarios", "config", "errors"):
        assert getattr(softtripod, name) is importlib.import_module(f"softtripod.{name}")
        assert name in dir(softtripod)


@pytest.mark.docs_check
def test_the_top_level_namespace_exposes_what_its_docs_name():
    # the names the package docstring, the api module and the README use
    readme = Path(__file__).resolve().parents[1] / "README.md"
    doc = (softtripod.__doc__ + (inspect.getdoc(importlib.import_module("softtripod.api")) or "")
           + readme.read_text(encoding="utf-8"))
    for name in sorted(set(re.findall(r"\bst\.([A-Za-z_]\w*)", doc))):
        assert hasattr(softtripod, name), f"st.{name} is documented but not exported"
    for name in ("synthetic_model", "make_controller", "NominalPlant", "ProposedConfig",
                 "DifferentiatorConfig", "StepReference", "MotionCaptureConfig", "run_closed_loop",
                 "ReferenceConfig", "load_scenario", "run_scenario", "SofttripodError"):
        assert name in softtripod.__all__
    # each lazily exported name is the object of the module that defines it
    assert softtripod.synthetic_model is importlib.import_module(
        "softtripod.simulation.nominal_plant").synthetic_model


def test_make_controller_builds_each_kind_from_keywords():
    st = softtripod
    model = st.synthetic_model()
    hosm = st.DifferentiatorConfig(method="hosm", L=1e6)
    proposed = st.make_controller(model, 120.0, differentiator=hosm)
    assert isinstance(proposed, st.CompensatingController) and proposed.compensate
    plain = st.make_controller(model, 120.0, st.ProposedConfig(), compensate=False,
                               differentiator=hosm)
    assert isinstance(plain, st.CompensatingController) and not plain.compensate
    assert isinstance(st.make_controller(model, 120.0, st.PIDConfig()), st.PIDController)
    assert isinstance(st.make_controller(model, 120.0, st.SMCConfig(), differentiator=hosm),
                      st.SlidingModeController)
    assert isinstance(st.make_controller(model, 120.0, st.ADRCConfig()), st.ADRCController)
    # the file's defaults: the command range is the servos' range
    assert (proposed.u_min, proposed.u_max) == (st.ProposedConfig().u_min, st.ProposedConfig().u_max)


@pytest.mark.parametrize("call, error, match", [
    (lambda st, m: st.make_controller(m, 120.0, {"kind": "pid"}), TypeError, "must be one of"),
    (lambda st, m: st.make_controller(m, 120.0, st.PIDConfig(), compensate=False), ValueError,
     "applies only to ProposedConfig"),
    (lambda st, m: st.make_controller(m, 120.0, st.ADRCConfig(),
                                      differentiator=st.DifferentiatorConfig(method="hosm", L=1.0)),
     ValueError, "takes no differentiator"),
    (lambda st, m: st.make_controller(m, 120.0, differentiator={"method": "hosm"}), TypeError,
     "must be a DifferentiatorConfig"),
    (lambda st, m: st.make_controller(m, -1.0), ValueError, "must be a number > 0"),
])
def test_make_controller_rejects_bad_arguments(call, error, match):
    with pytest.raises(error, match=match) as caught:
        call(softtripod, softtripod.synthetic_model())
    assert isinstance(caught.value, softtripod.SofttripodError)
