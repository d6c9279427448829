"""Shared fixtures: the shipped example cells, their robots and collision worlds."""

from __future__ import annotations

import pytest

from robots.cell import Cell, load_cell
from robots.collision import CollisionWorld
from robots.examplegen import CELLS
from robots.robot import Robot, load_robot


@pytest.fixture(scope="session")
def ur5_cell() -> Cell:
    return load_cell(CELLS / "ur5-drill-plate.yaml")


@pytest.fixture(scope="session")
def panda_cell() -> Cell:
    return load_cell(CELLS / "panda-layup-mold.yaml")


@pytest.fixture(scope="session")
def ur5(ur5_cell: Cell) -> Robot:
    return load_robot(ur5_cell)


@pytest.fixture(scope="session")
def panda(panda_cell: Cell) -> Robot:
    return load_robot(panda_cell)


@pytest.fixture(scope="session")
def ur5_world(ur5: Robot, ur5_cell: Cell) -> CollisionWorld:
    return CollisionWorld.for_cell(ur5, ur5_cell, "drill-5")
