"""What the tests of this package share outside pytest's conftest (a module of that name exists in each test
folder, so it cannot be imported by name when pytest collects several folders at once)."""
from __future__ import annotations

import os

import pytest


def missing_data(message: str):
    """Skip a test whose data is missing; with ``CI=true`` in the environment, fail it instead."""
    if os.environ.get("CI", "").lower() == "true":
        pytest.fail(f"{message} (CI=true: missing data fails)")
    pytest.skip(message)
