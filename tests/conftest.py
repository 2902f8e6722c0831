"""Shared fixtures. Catalogue: a writable copy of the embedded catalogue's data files."""

import shutil

import pytest

from pstopt.catalog import DEFAULT_CATALOG_DIR


@pytest.fixture
def catalog_copy(tmp_path):
    """A copy of the default catalogue (data files only) in ``tmp_path/catalog``."""
    root = tmp_path / "catalog"
    shutil.copytree(DEFAULT_CATALOG_DIR, root, ignore=shutil.ignore_patterns("*.py", "__pycache__"))
    return root
