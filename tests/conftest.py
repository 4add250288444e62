import os
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))


def shared_dir() -> Path:
    env = os.environ.get("RELAYMAP_SHARED")
    if env:
        return Path(env)
    return ROOT.parent / "shared"


@pytest.fixture(scope="session")
def shared() -> Path:
    d = shared_dir()
    if not (d / "maps").is_dir():
        pytest.fail(f"../shared/maps not found at {d}; set RELAYMAP_SHARED")
    return d
