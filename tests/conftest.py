import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))


def pytest_collection_modifyitems(config, items):
    """A browser test needs Debian's Chromium, so it is a ``system`` test too: the lane
    without root (``-m "not slow and not system"``) deselects it instead of failing."""
    for item in items:
        if item.get_closest_marker("browser") and not item.get_closest_marker("system"):
            item.add_marker(pytest.mark.system)
