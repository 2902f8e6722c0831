"""Shared fixtures. Catalogue: a writable copy of the embedded catalogue's data files.

Under CI (``CI=true``) the property tests draw their examples deterministically, so that a
failure in CI repeats on the next run and prints the blob to reproduce it; elsewhere hypothesis
draws new examples each run.
"""

import os
import shutil

import pytest
from hypothesis import settings

from pstopt.catalog import DEFAULT_CATALOG_DIR

#: Under CI (``CI=true``) what a test needs is installed by ``.ci/run``: its absence fails.
IN_CI = os.environ.get("CI", "").lower() == "true"

settings.register_profile("ci", derandomize=True, print_blob=True)
if IN_CI:
    settings.load_profile("ci")


def skip_or_fail(why: str):
    """Skip the test for want of ``why``; under CI fail instead (``.ci/run`` installs it)."""
    if IN_CI:
        pytest.fail(why)
    pytest.skip(why)


@pytest.fixture
def catalog_copy(tmp_path):
    """A copy of the default catalogue (data files only) in ``tmp_path/catalog``."""
    root = tmp_path / "catalog"
    shutil.copytree(DEFAULT_CATALOG_DIR, root, ignore=shutil.ignore_patterns("*.py", "__pycache__"))
    return root
