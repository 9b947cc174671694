from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
WILLOW = ROOT / "configs" / "maps" / "willow" / "willow-2010-02-18-0.10.yaml"


@pytest.fixture
def willow_yaml() -> Path:
    return WILLOW
