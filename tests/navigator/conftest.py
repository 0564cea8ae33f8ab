"""The navigator's fixtures: the services' cores in this process, one set per test module."""

from __future__ import annotations

import pytest

from tsnav.ops.inprocess import InProcessServices


@pytest.fixture(scope="module")
def services():
    s = InProcessServices()
    yield s
    s.close()
