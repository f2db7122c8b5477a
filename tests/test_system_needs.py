"""``require_system``: a test that needs a system package names the Debian packages when it is
missing, and fails instead of skipping under ``TWOLINK_REQUIRE_SYSTEM=1`` (what ``.ci/run``
sets), so that CI can never pass by skipping."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import pytest

CI = Path(__file__).resolve().parents[1] / ".ci" / "run"


def _missing(require_system, monkeypatch, name: str) -> None:
    need = require_system.needs[name]
    monkeypatch.setitem(
        require_system.needs, name, dataclasses.replace(need, probe=lambda: "libfoo.so is gone")
    )


@pytest.mark.parametrize("name", ["egl", "vulkan", "xvfb", "chromium"])
def test_a_missing_package_skips_naming_the_debian_packages(require_system, monkeypatch, name):
    monkeypatch.delenv("TWOLINK_REQUIRE_SYSTEM", raising=False)
    _missing(require_system, monkeypatch, name)
    with pytest.raises(pytest.skip.Exception) as info:
        require_system(name)
    text = str(info.value)
    assert "libfoo.so is gone" in text
    for package in require_system.needs[name].packages:
        assert package in text
    assert f"apt-get install {' '.join(require_system.needs[name].packages)}" in text


@pytest.mark.parametrize("value", ["1", "yes"])
def test_with_require_system_set_it_fails_instead(require_system, monkeypatch, value):
    monkeypatch.setenv("TWOLINK_REQUIRE_SYSTEM", value)
    _missing(require_system, monkeypatch, "egl")
    with pytest.raises(pytest.fail.Exception, match="libegl1 .*TWOLINK_REQUIRE_SYSTEM"):
        require_system("egl")


def test_zero_or_unset_means_skip(require_system, monkeypatch):
    monkeypatch.setenv("TWOLINK_REQUIRE_SYSTEM", "0")
    _missing(require_system, monkeypatch, "vulkan")
    with pytest.raises(pytest.skip.Exception):
        require_system("vulkan")


def test_ci_installs_every_package_the_tests_name_and_requires_them(require_system):
    text = CI.read_text()
    (block,) = re.findall(r"APT_PACKAGES=\(([^)]*)\)", text)
    installed = set(block.split())
    for need in require_system.needs.values():
        assert set(need.packages) <= installed, need.packages
    assert re.search(r"^export TWOLINK_REQUIRE_SYSTEM=1$", text, re.M)


def test_the_readme_names_the_packages(require_system):
    readme = (CI.parents[1] / "README.md").read_text()
    for need in require_system.needs.values():
        for package in need.packages:
            assert package in readme, package


def test_this_machine_has_what_the_probes_look_for(require_system):
    """On a machine set up by .ci/run every probe passes (elsewhere: the skip says why)."""
    require_system("egl", "vulkan")
