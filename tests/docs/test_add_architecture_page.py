"""The architecture written out in docs/add_architecture.md passes the contract tests.

The page's code is executed (as every docs example is), its class registered for
the duration of the test, and the registry-wide contract tests of
``tests/models/test_contract.py`` called on it by name.
"""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path

import pytest

from rgp_zoo.models import ARCHITECTURES, list_architectures

ROOT = Path(__file__).resolve().parents[2]
PAGE = ROOT / "docs" / "add_architecture.md"


def _contract_module():
    spec = importlib.util.spec_from_file_location(
        "_docs_contract", ROOT / "tests" / "models" / "test_contract.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture
def registered(tmp_path, monkeypatch):
    (code,) = re.findall(r"```python\n(.*?)```", PAGE.read_text(), flags=re.S)
    monkeypatch.chdir(tmp_path)
    namespace: dict = {"__name__": "__example__"}
    exec(compile(code, PAGE.name, "exec"), namespace)
    arch = namespace["BayesAR1"]()
    list_architectures()  # fill the registry first: it is built lazily
    monkeypatch.setitem(ARCHITECTURES, arch.name, arch)
    return arch.name


@pytest.mark.timeout(300)
def test_the_page_architecture_passes_the_contract_tests(registered):
    contract = _contract_module()
    contract.test_model_and_guide_traces(registered)
    contract.test_fit_predict_shapes_and_determinism(registered)
    contract.test_needs_control_is_enforced(registered)
    assert registered in list_architectures()


def test_the_registration_is_undone_after_the_test():
    assert "bayes_ar1" not in list_architectures()
