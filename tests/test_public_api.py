"""The public API: every exported name resolves, lazily, from the package that lists it."""

from __future__ import annotations

import importlib
import subprocess
import sys

import pytest

import stagectl

SUBPACKAGES = ["stagectl.control", "stagectl.metrics", "stagectl.nonlinear",
               "stagectl.mechanics", "stagectl.estimation", "stagectl.tuning", "stagectl.sim",
               "stagectl.params", "stagectl.plants", "stagectl.kinematics", "stagectl.stages"]


@pytest.mark.parametrize("package", ["stagectl", *SUBPACKAGES])
def test_every_exported_name_resolves(package):
    mod = importlib.import_module(package)
    assert mod.__all__, f"{package} exports nothing"
    for name in mod.__all__:
        obj = getattr(mod, name)
        assert obj is not None
        assert name in dir(mod)


def test_subpackage_names_are_the_module_objects():
    import stagectl.metrics as metrics
    from stagectl.metrics.step import step_metrics

    assert metrics.step_metrics is step_metrics is stagectl.step_metrics


@pytest.mark.parametrize("package", ["stagectl", "stagectl.metrics", "stagectl.tuning"])
def test_unknown_name_is_an_attribute_error(package):
    mod = importlib.import_module(package)
    with pytest.raises(AttributeError, match="has no attribute 'no_such_name'"):
        mod.no_such_name  # noqa: B018


def test_importing_the_packages_imports_no_heavy_dependency():
    code = ("import sys, stagectl, " + ", ".join(SUBPACKAGES[:6]) + "\n"
            "print(sorted(m for m in ('numba', 'casadi', 'filterpy', 'control') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
