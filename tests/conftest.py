"""Test-session settings: keep the FE compliance cache out of the user's home folder."""

import os

import pytest
from hypothesis import settings

# CI runs the generated-input tests on a fixed sequence of examples (derandomized, no example
# database), so a green run is reproducible; a developer's runs keep exploring new examples
settings.register_profile("ci", derandomize=True, database=None)
if os.environ.get("CI"):
    settings.load_profile("ci")


@pytest.fixture(scope="session", autouse=True)
def _private_cache_dir(tmp_path_factory):
    """Point LABQC_CACHE_DIR at a per-session temporary folder (restored afterwards)."""
    old = os.environ.get("LABQC_CACHE_DIR")
    os.environ["LABQC_CACHE_DIR"] = str(tmp_path_factory.mktemp("labqc-cache"))
    yield
    if old is None:
        os.environ.pop("LABQC_CACHE_DIR", None)
    else:
        os.environ["LABQC_CACHE_DIR"] = old
