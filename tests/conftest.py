import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from bench.common import shared_dir, shared_maps_missing  # noqa: E402


@pytest.fixture(scope="session")
def shared_maps() -> Path:
    """The shared maps folder: ../shared/maps beside the checkout, or $RELAYMAP_SHARED/maps.

    Every test that needs shared data takes this fixture (or ``shared_map``). A missing folder FAILS the
    test, naming the path looked for and the environment variable; it never skips, so a checkout without
    the data cannot pass by running fewer tests."""
    maps = shared_dir() / "maps"
    if not maps.is_dir():
        pytest.fail(shared_maps_missing(maps), pytrace=False)
    return maps


@pytest.fixture(scope="session")
def shared_map(shared_maps):
    """load(name) -> (grid, meta) of the shared map maps/<name>.yaml (a fresh copy on every call)."""
    from mapcore.mapio import load_map

    def load(name: str):
        path = shared_maps / f"{name}.yaml"
        if not path.is_file():
            pytest.fail(f"shared map {path} not found", pytrace=False)
        return load_map(path)

    return load
