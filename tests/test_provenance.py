"""Where a store or a figure was made (dogm_pipeline/provenance.py)."""

from __future__ import annotations

import json
from importlib.metadata import version

from dogm_pipeline import provenance


def test_environment_names_the_code_machine_and_packages():
    env = provenance.environment()
    assert env["code"].startswith(version("dogm-flow"))
    assert env["machine"] and env["cpu"] and env["python"].count(".") == 2
    assert env["simd"] in ("AVX512F", "AVX2", "AVX", "SSE42", "baseline")
    assert set(env["packages"]) == set(provenance.FIGURE_PACKAGES)
    # the versions of what is installed, None for what is not
    assert env["packages"]["numba"] == version("numba")
    assert env["packages"]["numpy"] == version("numpy")
    json.dumps(env)  # reports print it as JSON


def test_environment_of_a_package_that_is_not_installed(monkeypatch):
    monkeypatch.setattr(provenance, "FIGURE_PACKAGES", ("numpy", "no-such-package-dogm"))
    env = provenance.environment()
    assert env["packages"] == {"numpy": version("numpy"), "no-such-package-dogm": None}
