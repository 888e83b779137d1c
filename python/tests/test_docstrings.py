"""Every public docstring of ``uibo`` is numpydoc and complete, checked by ``numpydoc.validate``.

Checked: each class and function named in ``__all__`` of ``uibo``, ``uibo.field``,
``uibo.plot``, ``uibo.sklearn`` and ``uibo.distributed``, and the public methods and properties
of those classes, their own and those they inherit from a uibo class (``uibo.Planner`` inherits
``observe``, ``posterior``, ... from the native ``uibo._uibo.Planner``). The names of
``__all__`` that are data, modules or type aliases cannot carry a docstring of their own; they
are listed in ``NOT_DOCUMENTABLE``, and any other name must be checked.

The error codes enforced, as ``numpydoc.validate`` numbers them:

- GL03: a double blank line.
- GL05: a line indented with tabs.
- GL06: an unknown section.
- GL07: sections out of numpydoc's order.
- GL08: no docstring.
- GL09: a deprecation directive that is not the start of the extended summary.
- GL10: a reST directive without its two colons.
- SS01: no one-line summary.
- SS02: the summary does not start with a capital letter.
- SS03: the summary does not end with a period.
- SS04: the summary starts with whitespace.
- SS06: the summary is longer than one line.
- PR01: a parameter of the signature is not documented.
- PR02: a documented parameter is not in the signature.
- PR03: the parameters are documented in another order than the signature's.
- PR04: a parameter has no type.
- PR05: a parameter type ends with a period.
- PR06: "integer", "boolean" or "string" where numpydoc writes int, bool, str.
- PR07: a parameter has no description.
- PR08: a parameter description does not start with a capital letter.
- PR09: a parameter description does not end with a period.
- PR10: no space before the colon of a parameter.
- RT01: no Returns section although the callable returns something (not checked on
  properties, classes, ``__init__``/``__new__``, or callables that return None).
- RT03: a return value has no description.
- RT04: a return description does not start with a capital letter.
- RT05: a return description does not end with a period.
- YD01: a generator without a Yields section.
- SA02: a See Also description does not end with a period.
- SA03: a See Also description does not start with a capital letter.
- SA04: a See Also entry has no description.
- EX01: no Examples section, on the classes and functions of ``__all__`` (their methods and
  properties are shown in the class's examples).

Not enforced: GL01/GL02 (where the quotes of the string literal sit: a native docstring is
made of Rust ``///`` lines and has none), SS05 (the package writes its summaries in the third
person, "Fits ...", "Reads ..."), ES01 (an extended summary where it helps, not on every
property), RT02 (a single named return, ``self : GaussianProcess``, as scikit-learn writes it)
and SA01 (See Also where it helps).

What numpydoc cannot see, and how this file makes up for it:

- RT01 for native callables. numpydoc checks RT01 only on pure-Python functions
  (``inspect.isfunction``), reading their source for ``return``; a pyo3 function or method has
  neither. Here a native callable whose return annotation in ``python/uibo/_uibo.pyi`` is not
  ``None`` must have a Returns section (stubtest keeps those annotations true to the module).
- Native signatures. numpydoc takes the parameters for PR01-PR03 from ``inspect.signature``,
  which reads pyo3's ``__text_signature__``, and quietly takes no parameters when that fails;
  ``test_native_signatures_are_readable`` makes sure it never fails (except on the exception
  classes, which take the builtin exception's arguments and document none).
- Dataclasses. ``Results`` and ``uibo.field.Replay`` (returned by functions, not built by
  users) document their fields under Attributes and ``SafetyOptions`` under Parameters, while
  numpydoc compares the signature with Parameters only; for a dataclass, PR01-PR03 are
  recomputed here against the fields and the entries of both sections.

The stub's docstrings are what editors show, so ``test_stub_docstrings_match_the_module``
keeps them equal to the native ones (stubtest compares signatures, not docstrings).
"""

from __future__ import annotations

import ast
import dataclasses
import importlib
import inspect
import pydoc
import re
import types
from pathlib import Path
from typing import Any, NamedTuple

import numpydoc.validate
import pytest
from numpydoc.docscrape import NumpyDocString

import uibo
import uibo._uibo as native
import uibo.distributed  # noqa: F401  (imported for the collection below)
import uibo.field  # noqa: F401
import uibo.plot  # noqa: F401
import uibo.sklearn  # noqa: F401

MODULES = ("uibo", "uibo.field", "uibo.plot", "uibo.sklearn", "uibo.distributed")

# Names of __all__ that are neither a class nor a function, so hold no docstring of their own.
NOT_DOCUMENTABLE = {
    "uibo.__version__": "a str",
    "uibo.field": "a module (its docstring is the module's)",
    "uibo.plot": "a module (its docstring is the module's)",
    "uibo.plot.ResultsLike": "a type alias (documented by its #: comment, which Sphinx reads)",
    "uibo.plot.HEATMAP_CELLS": "an int (documented by its #: comment, which Sphinx reads)",
    "uibo.plot.PALETTE": "a tuple (documented by its #: comment, which Sphinx reads)",
}

ENFORCED = frozenset(
    "GL03 GL05 GL06 GL07 GL08 GL09 GL10 SS01 SS02 SS03 SS04 SS06 "
    "PR01 PR02 PR03 PR04 PR05 PR06 PR07 PR08 PR09 PR10 RT01 RT03 RT04 RT05 YD01 "
    "SA02 SA03 SA04 EX01".split()
)
TOP_LEVEL_ONLY = frozenset({"EX01"})

STUB = Path(__file__).resolve().parents[1] / "uibo" / "_uibo.pyi"

NATIVE_CALLABLES = (
    types.BuiltinFunctionType,
    types.MethodDescriptorType,
    types.ClassMethodDescriptorType,
)
NATIVE_PROPERTIES = (types.GetSetDescriptorType, types.MemberDescriptorType)


class Target(NamedTuple):
    """One checked object: its import path, the object, and whether ``__all__`` names it."""

    path: str
    obj: Any
    top: bool


def _member(attr: Any) -> Any | None:
    """The object numpydoc should validate for a class attribute, or None if it is no method or
    property: dataclass field defaults (documented with the class) and descriptors other
    libraries add (scikit-learn's ``set_fit_request`` and friends) are not."""
    if isinstance(attr, (classmethod, staticmethod)):
        attr = attr.__func__
    if inspect.isfunction(attr) or isinstance(attr, property):
        return attr
    if isinstance(attr, NATIVE_CALLABLES + NATIVE_PROPERTIES):
        return attr
    return None


def _is_uibo(cls: type) -> bool:
    return cls.__module__ == "uibo" or cls.__module__.startswith("uibo.")


def _collect() -> tuple[dict[str, Target], set[str]]:
    """Every checked object by import path, and the names of ``__all__`` that are not."""
    targets: dict[str, Target] = {}
    others: set[str] = set()
    for module_name in MODULES:
        module = importlib.import_module(module_name)
        for name in module.__all__:
            path = f"{module_name}.{name}"
            obj = getattr(module, name)
            if inspect.isclass(obj):
                targets[path] = Target(path, obj, True)
                seen: set[str] = set()
                for klass in obj.__mro__:  # the class's own members first, then inherited
                    if not _is_uibo(klass):  # builtins, scikit-learn's bases: not uibo's
                        continue
                    for attr_name, attr in vars(klass).items():
                        if attr_name.startswith("_") or attr_name in seen:
                            continue
                        seen.add(attr_name)
                        if _member(attr) is not None:
                            member = f"{path}.{attr_name}"
                            targets[member] = Target(member, getattr(obj, attr_name), False)
            elif inspect.isfunction(obj) or isinstance(obj, types.BuiltinFunctionType):
                targets[path] = Target(path, obj, True)
            else:
                others.add(path)
    return targets, others


TARGETS, OTHERS = _collect()


def _stub() -> dict[str, Any]:
    """The stub's definitions by qualified name (``f``, ``Class``, ``Class.method``): the
    ``ast`` node of each, a list of them for overloads."""
    tree = ast.parse(STUB.read_text())
    defs: dict[str, Any] = {}

    def add(name: str, node: ast.AST) -> None:
        defs.setdefault(name, []).append(node)

    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            add(node.name, node)
        elif isinstance(node, ast.ClassDef):
            add(node.name, node)
            for item in node.body:
                if isinstance(item, (ast.FunctionDef, ast.AsyncFunctionDef)):
                    add(f"{node.name}.{item.name}", item)
    return defs


STUB_DEFS = _stub()


def _stub_name(obj: Any) -> str:
    """The stub's qualified name of a native callable."""
    if isinstance(obj, types.BuiltinFunctionType):
        return obj.__name__
    return f"{obj.__objclass__.__name__}.{obj.__name__}"


def _native_returns_something(obj: Any) -> bool:
    """Whether any stub overload of a native callable returns something other than None."""
    name = _stub_name(obj)
    if name not in STUB_DEFS:
        raise AssertionError(f"{name} is not in {STUB.name}: add it (stubtest would fail too)")
    return any(
        node.returns is None or ast.unparse(node.returns) != "None" for node in STUB_DEFS[name]
    )


def _names(entries: list[Any]) -> list[str]:
    """The parameter names of numpydoc entries (``a, b : float`` documents two)."""
    return [n.strip() for entry in entries for n in entry.name.split(",") if n.strip()]


def _dataclass_parameter_errors(cls: type) -> list[tuple[str, str]]:
    """PR01-PR03 of a dataclass against its fields, documented under Parameters or Attributes."""
    doc = NumpyDocString(inspect.getdoc(cls) or "")
    fields = [f.name for f in dataclasses.fields(cls) if f.init]
    documented = list(dict.fromkeys(_names(doc["Parameters"]) + _names(doc["Attributes"])))
    errors = []
    missing = [f for f in fields if f not in documented]
    if missing:
        errors.append(("PR01", f"Fields not documented (Parameters or Attributes): {missing}"))
    unknown = [n for n in _names(doc["Parameters"]) if n not in fields]
    if unknown:
        errors.append(("PR02", f"Unknown parameters {unknown}"))
    if not missing and [n for n in documented if n in fields] != fields:
        errors.append(("PR03", f"Fields documented in another order than {fields}"))
    return errors


def docstring_errors(target: Target) -> list[tuple[str, str]]:
    """The enforced numpydoc errors of one object, as ``(code, message)`` pairs."""
    errors = list(numpydoc.validate.validate(target.path)["errors"])
    obj = target.obj
    if inspect.isclass(obj) and dataclasses.is_dataclass(obj):
        errors = [e for e in errors if e[0] not in ("PR01", "PR02", "PR03")]
        errors += _dataclass_parameter_errors(obj)
    if isinstance(obj, NATIVE_CALLABLES) and obj.__doc__:
        # numpydoc leaves RT01 unchecked on native callables (see the module docstring).
        if _native_returns_something(obj) and not NumpyDocString(inspect.getdoc(obj))["Returns"]:
            errors.append(("RT01", "No Returns section found (the stub returns something)"))
    return [
        (code, message)
        for code, message in errors
        if code in ENFORCED and (target.top or code not in TOP_LEVEL_ONLY)
    ]


@pytest.mark.parametrize("path", sorted(TARGETS))
def test_docstring_is_complete_numpydoc(path):
    errors = docstring_errors(TARGETS[path])
    assert not errors, f"{path}:\n" + "\n".join(f"  {code} {message}" for code, message in errors)


def test_every_public_name_is_checked():
    assert OTHERS == set(NOT_DOCUMENTABLE)
    # What a reader reaches first is there, with its members, inherited ones included.
    for path in (
        "uibo.Planner",
        "uibo.Planner.suggest",
        "uibo.Planner.observe",
        "uibo.Planner.model",
        "uibo.GaussianProcess.fit",
        "uibo.GaussianProcess.lengthscale",
        "uibo.Suggestion.risk",
        "uibo.field.VibrationEstimator.push_many",
        "uibo.sklearn.UncertainGaussianProcessRegressor.fit",
        "uibo.distributed.run_sweep",
        "uibo.plot.figure3",
        "uibo.UiboError",
    ):
        assert path in TARGETS, path


def test_native_signatures_are_readable():
    checked = 0
    for target in TARGETS.values():
        obj = target.obj
        if isinstance(obj, NATIVE_CALLABLES) or (
            inspect.isclass(obj)
            and obj.__module__.startswith("uibo")
            and not issubclass(obj, BaseException)
            and getattr(native, obj.__name__, None) is obj
        ):
            inspect.signature(obj)  # raises ValueError when pyo3 gave no text signature
            checked += 1
    assert checked >= 20


def test_stub_docstrings_match_the_module():
    """Each public native class, its methods and properties, and each public native function
    have the same docstring in the stub (the first overload's, for an overloaded method)."""
    public = {name for name in uibo.__all__ + uibo.field.__all__ if hasattr(native, name)}
    compared = 0
    for name in sorted(public | {"Planner"}):  # uibo.Planner inherits from the native Planner
        obj = getattr(native, name)
        if not (inspect.isclass(obj) or isinstance(obj, types.BuiltinFunctionType)):
            continue
        names = [name]
        if inspect.isclass(obj):
            names += [
                f"{name}.{attr}"
                for attr, value in vars(obj).items()
                if not attr.startswith("_") and _member(value) is not None
            ]
        for qualified in names:
            runtime = obj if qualified == name else getattr(obj, qualified.split(".", 1)[1])
            assert qualified in STUB_DEFS, f"{qualified} is not in {STUB.name}"
            stub_doc = ast.get_docstring(STUB_DEFS[qualified][0])
            assert stub_doc == inspect.cleandoc(runtime.__doc__ or ""), (
                f"the docstring of {qualified} in {STUB.name} differs from the module's"
            )
            compared += 1
    assert compared >= 50


def test_help_on_the_planner_reads_like_scikit_learn():
    text = pydoc.render_doc(uibo.Planner, renderer=pydoc.plaintext)
    assert "Planner(model, bounds, *, method='uibo'" in text
    assert "Parameters\n |  ----------\n |  model : GaussianProcess" in text
    # The inherited native methods show their numpydoc too.
    assert re.search(r"\n \|  observe\((self, /, )?x, y, x_cov=None\)\n", text)
    assert text.count("Parameters\n |      ----------") >= 4


def _undocumented(x, y):
    return x + y


def _incomplete(x, y):
    """Adds two numbers

    Parameters
    ----------
    x : float
        The first.
    z : float
        Not a parameter.
    """
    return x + y


def test_the_check_fails_on_missing_and_incomplete_docstrings():
    here = __name__
    missing = docstring_errors(Target(f"{here}._undocumented", _undocumented, True))
    assert [code for code, _ in missing] == ["GL08"]
    incomplete = {
        code for code, _ in docstring_errors(Target(f"{here}._incomplete", _incomplete, True))
    }
    assert {"SS03", "PR01", "PR02", "RT01", "EX01"} <= incomplete
    # EX01 only on the objects of __all__; a native callable without Returns is an RT01.
    as_member = {c for c, _ in docstring_errors(Target(f"{here}._incomplete", _incomplete, False))}
    assert "EX01" not in as_member
    assert _native_returns_something(native.get_num_threads)
    assert not _native_returns_something(native.set_num_threads)
    assert not _native_returns_something(native.GaussianProcess.add)
