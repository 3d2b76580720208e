from pathlib import Path

import numpy as np
import pytest

SHARED_DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """The benchmark data folder beside the repository (present in CI)."""
    assert SHARED_DATA.is_dir(), f"benchmark data not found at {SHARED_DATA}"
    return SHARED_DATA
