"""The versions a manifest records, against ``importlib.metadata``'s full parse of each package."""

from importlib import metadata

from twolink_mj.runs.environment import PACKAGES, _version, package_versions


def test_the_header_scan_reads_every_installed_distributions_version():
    # Every distribution of this environment, not only the run's: wheels and editable installs
    # write METADATA with and without a long description after the headers.
    names = {d.metadata["Name"] for d in metadata.distributions()}
    assert len(names) > len(PACKAGES)
    for name in sorted(names):
        assert _version(name) == metadata.version(name), name


def test_a_missing_package_is_recorded_as_not_installed(monkeypatch):
    monkeypatch.setattr(
        "twolink_mj.runs.environment.PACKAGES", ("numpy", "no-such-package-twolink")
    )
    versions = package_versions()
    assert versions["numpy"] == metadata.version("numpy")
    assert versions["no-such-package-twolink"] == "not installed"
