"""Every public function and class documents every parameter (numpydoc).

In the manner of python-control's ``control/tests/docstrings_test.py``: walk the
public API - ``stagectl.__all__`` and the ``__all__`` of each subpackage - and, for
each function, each class constructor and each public method defined in a public
class, parse the docstring with ``numpydoc.docscrape`` and require an entry for
every argument of the signature in its ``Parameters`` (or ``Other Parameters``)
section.  Dataclasses may document their fields (the constructor's arguments) under
``Attributes``.  A quantity (a ``float`` or array type, not a count or a boolean mask)
states its unit in brackets (``[m]``, ``[1]`` for a ratio, ``[V/(m*s)]``).
"""

from __future__ import annotations

import dataclasses
import importlib
import inspect
import re
import warnings

import pytest

numpydoc = pytest.importorskip("numpydoc.docscrape")

PACKAGES = ["stagectl", "stagectl.params", "stagectl.plants", "stagectl.sim",
            "stagectl.control", "stagectl.metrics", "stagectl.nonlinear",
            "stagectl.mechanics", "stagectl.kinematics", "stagectl.estimation",
            "stagectl.tuning", "stagectl.stages", "stagectl.stages.vcm_xy",
            "stagectl.stages.flexure_xy", "stagectl.stages.pzt_xy", "stagectl.stages.rrr"]

#: types that are measured quantities and so carry a unit (counts and indices, ``int``,
#: and boolean masks need none)
_NUMERIC = re.compile(r"\b(float|array_like|ndarray|array)\b")
#: a unit in brackets: [m], [1], [V/(m*s)], [Hz] ..., or an explicit "no unit"
_UNIT = re.compile(r"\[[^\]]+\]|\bdimensionless\b|\bno unit\b")


def _public_objects():
    seen = {}
    for pkg in PACKAGES:
        mod = importlib.import_module(pkg)
        for name in getattr(mod, "__all__", []):
            obj = getattr(mod, name)
            obj = getattr(obj, "py_func", obj)          # a numba-compiled function
            if (inspect.isclass(obj) or inspect.isfunction(obj)) and \
                    getattr(obj, "__module__", "").startswith("stagectl"):
                seen.setdefault(f"{obj.__module__}.{obj.__qualname__}", obj)
    return seen


def _callables():
    """(qualified name, callable, docstring, is_dataclass) for every checked entry."""
    out = []
    for qual, obj in sorted(_public_objects().items()):
        if inspect.isfunction(obj):
            out.append((qual, obj, obj.__doc__, False))
            continue
        out.append((qual, obj, obj.__doc__, dataclasses.is_dataclass(obj)))
        for name, member in vars(obj).items():
            if name.startswith("_"):
                continue
            func = member.__func__ if isinstance(member, (classmethod, staticmethod)) else member
            if inspect.isfunction(func):
                out.append((f"{qual}.{name}", func, func.__doc__, False))
    return out


CALLABLES = _callables()


def _arguments(obj) -> list[inspect.Parameter]:
    try:
        sig = inspect.signature(obj)
    except (TypeError, ValueError):      # pragma: no cover - builtins
        return []
    return [p for n, p in sig.parameters.items()
            if n not in ("self", "cls") and not n.startswith("_")]


def _documented(doc: str, *, dataclass: bool) -> dict[str, tuple[str, str]]:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")          # unknown section titles are not our concern
        parsed = numpydoc.NumpyDocString(inspect.cleandoc(doc or ""))
    sections = ["Parameters", "Other Parameters"] + (["Attributes"] if dataclass else [])
    names = {}
    for section in sections:
        for p in parsed[section]:
            for n in p.name.split(","):
                names[n.strip().lstrip("*")] = (p.type, " ".join(p.desc))
    return names


def test_the_walk_finds_the_public_api():
    names = {q.rsplit(".", 1)[-1] for q, *_ in CALLABLES}
    for expected in ("simulate", "step_metrics", "DiscretePID", "load_vcm", "design_rule",
                     "tracking_errors", "ConstantJacobianStage"):
        assert expected in names
    assert len(CALLABLES) > 150


def _problems(qual, obj, doc, is_dc) -> list[str]:
    """What is wrong with the documentation of ``obj``'s parameters (empty: nothing)."""
    args = _arguments(obj)
    if not args:
        return []
    if not doc:
        return [f"{qual} has no docstring"]
    documented = _documented(doc, dataclass=is_dc)
    missing = [p.name for p in args if p.name not in documented]
    if missing:
        return [f"{qual}: parameters not documented: {', '.join(missing)}"]
    no_unit = [p.name for p in args
               if _NUMERIC.search(documented[p.name][0] or "")
               and "bool" not in (documented[p.name][0] or "")
               and not _UNIT.search(documented[p.name][1] + documented[p.name][0])]
    if no_unit:
        return [f"{qual}: numeric parameters without a [unit]: {', '.join(no_unit)}"]
    return []


@pytest.mark.parametrize("qual, obj, doc, is_dc", CALLABLES, ids=[c[0] for c in CALLABLES])
def test_parameters_documented(qual, obj, doc, is_dc):
    problems = _problems(qual, obj, doc, is_dc)
    assert not problems, problems[0]


def _undocumented(a, b, *, scale=1.0, **options):
    """Two of four parameters documented, one without a unit.

    Parameters
    ----------
    a : float
        Length [m].
    scale : float
        A factor.
    """


@dataclasses.dataclass
class _Fields:
    """Fields documented as attributes.

    Attributes
    ----------
    x : float
        Position [m].
    n : int
        A count.
    """

    x: float
    n: int


def test_the_checker_catches_what_it_should():
    doc = _undocumented.__doc__
    assert _problems("f", _undocumented, doc, False) == \
        ["f: parameters not documented: b, options"]
    fixed = doc.replace("    scale : float", "    b : str\n        Name.\n    **options\n"
                        "        Passed on.\n    scale : float")
    assert _problems("f", _undocumented, fixed, False) == \
        ["f: numeric parameters without a [unit]: scale"]
    assert _problems("f", _undocumented, fixed.replace("A factor.", "A factor [1]."), False) == []
    assert _problems("f", _undocumented, None, False) == ["f has no docstring"]
    # dataclass fields count as documented under Attributes only for dataclasses
    assert _problems("C", _Fields, _Fields.__doc__, True) == []
    assert _problems("C", _Fields, _Fields.__doc__, False) == ["C: parameters not documented: x, n"]
