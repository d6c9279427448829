"""cellseq.robots: the physical world — cells, robots, kinematics, collision, motion, timing."""

from pathlib import Path

EXAMPLE_CELLS = Path(__file__).parent / "cells"
"""The shipped example cells, their part families and demos."""
