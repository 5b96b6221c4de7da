import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))


@pytest.fixture(autouse=True)
def _default_progress_setting(monkeypatch):
    """Every test starts from the default progress setting (bar on), whatever the
    environment the suite runs in sets: a test that needs the bar silenced or forced
    says so itself."""
    monkeypatch.delenv("ZERODYN_PROGRESS", raising=False)


def pytest_collection_modifyitems(config, items):
    """A browser test needs Debian's Chromium, so it is a ``system`` test too: the lane
    without root (``-m "not slow and not system"``) deselects it instead of failing."""
    for item in items:
        if item.get_closest_marker("browser") and not item.get_closest_marker("system"):
            item.add_marker(pytest.mark.system)
