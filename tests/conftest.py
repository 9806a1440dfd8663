"""Shared fixtures and markers for the hrc-ompl test suite."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
MOCAP_DIR = REPO_ROOT.parent / "shared" / "mocap"


def _cuda_available() -> bool:
    try:
        import torch
    except ImportError:
        return False
    return bool(torch.cuda.is_available())


def pytest_collection_modifyitems(config, items):
    skip_gpu = pytest.mark.skip(reason="no CUDA device on this machine")
    skip_mocap = pytest.mark.skip(reason=f"real mocap clips not found at {MOCAP_DIR}")
    has_gpu = None
    for item in items:
        if "gpu" in item.keywords:
            if has_gpu is None:
                has_gpu = _cuda_available()
            if not has_gpu:
                item.add_marker(skip_gpu)
        if "mocap" in item.keywords and not MOCAP_DIR.is_dir():
            item.add_marker(skip_mocap)


def pytest_addoption(parser):
    parser.addoption("--runslow", action="store_true", help="also run tests marked slow")


def pytest_runtest_setup(item):
    if "slow" in item.keywords and not item.config.getoption("--runslow"):
        pytest.skip("slow test: run with --runslow")


@pytest.fixture
def rng() -> np.random.Generator:
    """A fixed-seed generator: every test is reproducible."""
    return np.random.default_rng(12345)


@pytest.fixture(scope="session")
def mocap_dir() -> Path:
    """The shared real-mocap folder (tests using it are marked ``mocap``)."""
    if not MOCAP_DIR.is_dir():
        pytest.skip(f"real mocap clips not found at {MOCAP_DIR}")
    return MOCAP_DIR
