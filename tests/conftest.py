"""Shared fixtures: the repository root, the derivation scripts loaded by path, seeded generators."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from _repo import ROOT


@pytest.fixture
def rng():
    """A seeded generator: every test sees the same random points run to run."""
    return np.random.default_rng(20261213)


@pytest.fixture(scope="session")
def root() -> Path:
    return ROOT
