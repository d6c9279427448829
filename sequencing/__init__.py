"""cellseq.sequencing: learn the order of work on a part from demonstrations, and plan orders.

Sees the physical world only through arrays (`TaskSet`); never imports robots/ or service/.
The names below load on first use (PEP 562): training imports torch (`trainable`) and scipy,
the ranker lightgbm, and a caller that only reads task sets or catches an error should not
wait for them. Ordering a part with a linear model imports neither torch nor scipy.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

_EXPORTS = {
    "conditional_logit_order": "baselines",
    "conditional_logit_scores": "baselines",
    "nearest_neighbour_order": "baselines",
    "nearest_neighbour_scores": "baselines",
    "train_conditional_logit": "baselines",
    "BeamResult": "beam",
    "ScoredOrder": "beam",
    "beam_search": "beam",
    "exact_best": "beam",
    "ModelFileError": "errors",
    "TrainingError": "errors",
    "cross_validate": "evaluation",
    "BASE_FEATURES": "features",
    "FeatureError": "features",
    "FeatureSpec": "features",
    "LatticeTooLarge": "lattice",
    "Model": "model",
    "log_likelihood": "scoring",
    "next_task_scores": "scoring",
    "SequenceResult": "sequencer",
    "sequence_part": "sequencer",
    "TaskSet": "tasks",
    "TaskSetError": "tasks",
    "check_order": "tasks",
    "schedulable": "tasks",
    "TrainConfig": "trainconfig",
    "train": "training",
}

__all__ = [
    "BASE_FEATURES",
    "BeamResult",
    "FeatureError",
    "FeatureSpec",
    "LatticeTooLarge",
    "Model",
    "ModelFileError",
    "ScoredOrder",
    "SequenceResult",
    "TaskSet",
    "TaskSetError",
    "TrainConfig",
    "TrainingError",
    "beam_search",
    "check_order",
    "conditional_logit_order",
    "conditional_logit_scores",
    "cross_validate",
    "exact_best",
    "log_likelihood",
    "nearest_neighbour_order",
    "nearest_neighbour_scores",
    "next_task_scores",
    "schedulable",
    "sequence_part",
    "train",
    "train_conditional_logit",
]

if TYPE_CHECKING:
    from sequencing.baselines import (
        conditional_logit_order,
        conditional_logit_scores,
        nearest_neighbour_order,
        nearest_neighbour_scores,
        train_conditional_logit,
    )
    from sequencing.beam import BeamResult, ScoredOrder, beam_search, exact_best
    from sequencing.errors import ModelFileError, TrainingError
    from sequencing.evaluation import cross_validate
    from sequencing.features import BASE_FEATURES, FeatureError, FeatureSpec
    from sequencing.lattice import LatticeTooLarge
    from sequencing.model import Model
    from sequencing.scoring import log_likelihood, next_task_scores
    from sequencing.sequencer import SequenceResult, sequence_part
    from sequencing.tasks import TaskSet, TaskSetError, check_order, schedulable
    from sequencing.trainconfig import TrainConfig
    from sequencing.training import train


def __getattr__(name: str) -> Any:
    if name not in _EXPORTS:
        raise AttributeError(f"module 'sequencing' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"sequencing.{_EXPORTS[name]}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))
