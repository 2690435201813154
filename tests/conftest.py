"""Shared fixtures: the paper's arm, a seeded generator, the repository root."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import pdpso

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def repo_root() -> Path:
    """The repository root (the folder holding ``urdf/`` and ``pdpso/``)."""
    return ROOT


@pytest.fixture(scope="session")
def arm() -> pdpso.Arm:
    """The paper's 2-link arm (m1 = m2 = 1 kg, a1 = a2 = 1 m), loaded once per session.

    Tests must not mutate it; ``Arm.perturbed`` returns copies.
    """
    return pdpso.paper_arm()


@pytest.fixture
def rng() -> np.random.Generator:
    """A fresh generator with a fixed seed for every test (never the global RNG)."""
    return np.random.default_rng(20240611)
