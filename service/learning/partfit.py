"""Whether a model's features can read a part: the attributes and tools they are over.

A feature over a quantity the part lacks is off (zero) on the whole part, so a model of
another family (one driven by ``diameter``, asked to order molds that have none) would
return orders silently decided by what is left. Ordering refuses such a part, naming what
it lacks, unless the caller allows it (``--allow-missing-features``).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from sequencing.features import (
    CATEGORY_PAIR_FEATURES,
    TOOL_SET_FEATURES,
    quantity_of,
    split_name,
)
from sequencing.quantities import GEOMETRIC
from sequencing.tasks import TaskSet


class MissingFeatures(ValueError):
    """The part lacks attributes or tools the model's features read."""

    def __init__(self, model: str, part: str, missing: dict[str, list[str]]):
        self.missing = missing
        lacks = "; ".join(f"{what} ({', '.join(names)})" for what, names in missing.items())
        super().__init__(
            f"model {model} reads what part {part} lacks: {lacks}. Those features are off on "
            "this part, so its orders would be decided by the rest: give --allow-missing-features "
            "to order it anyway"
        )


def missing_features(names: Sequence[str], taskset: TaskSet) -> dict[str, list[str]]:
    """What the part lacks, each with the features that read it: ``{"attribute 'diameter'":
    ["attr:diameter", "rank:diameter"], "tool 'tack'": ["tool_early:tack"]}``."""
    missing: dict[str, list[str]] = {}
    for name in names:
        base, arg = split_name(name)
        quantity = quantity_of(name)
        if quantity is not None and quantity not in GEOMETRIC:
            values = taskset.attributes.get(quantity)
            if values is None or not np.isfinite(values).any():
                missing.setdefault(f"attribute {quantity!r}", []).append(name)
        elif base in CATEGORY_PAIR_FEATURES and arg is not None:
            labels = taskset.categories.get(arg)
            if labels is None or not any(labels):
                missing.setdefault(f"attribute {arg!r}", []).append(name)
        elif base in TOOL_SET_FEATURES and arg is not None and arg not in taskset.tools:
            missing.setdefault(f"tool {arg!r}", []).append(name)
    return missing


def check_fit(model_name: str, names: Sequence[str], taskset: TaskSet) -> None:
    """MissingFeatures when the part lacks what any of the features ``names`` reads."""
    missing = missing_features(names, taskset)
    if missing:
        raise MissingFeatures(model_name, taskset.part_id, missing)
