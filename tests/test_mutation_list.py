"""The mutation check's own list (tools/mutation_check.py) still applies: each mutation's
text occurs exactly once in its module, changes it, and names mapped test files that
exist, so a refactoring cannot silently turn mutations into no-ops."""

import importlib.util
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("mutation_check", ROOT / "tools" / "mutation_check.py")
mc = importlib.util.module_from_spec(_spec)
sys.modules.setdefault("mutation_check", mc)        # dataclasses look the module up there
_spec.loader.exec_module(mc)


def test_list_is_large_and_spread():
    ids = [m.id for m in mc.MUTATIONS]
    assert len(ids) == len(set(ids)) and len(ids) >= 30
    assert {m.path for m in mc.MUTATIONS} == set(mc.MODULE_TESTS)


@pytest.mark.parametrize("m", mc.MUTATIONS, ids=[m.id for m in mc.MUTATIONS])
def test_mutation_applies_once(m):
    src = mc._resolve(ROOT, m.path).read_text()
    assert src.count(m.old) == 1, f"{m.id}: text to replace occurs {src.count(m.old)} times"
    assert m.new != m.old
    tests = mc._tests_for(m, ROOT, full=False)
    assert len(tests) >= 2 and all((ROOT / t).exists() for t in tests)
