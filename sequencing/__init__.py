"""cellseq.sequencing: learn the order of work on a part from demonstrations, and plan orders.

Sees the physical world only through arrays (`TaskSet`); never imports robots/ or service/.
"""

from sequencing.baselines import (
    conditional_logit_order,
    conditional_logit_scores,
    nearest_neighbour_order,
    nearest_neighbour_scores,
    train_conditional_logit,
)
from sequencing.beam import BeamResult, ScoredOrder, beam_search, exact_best
from sequencing.demonstrator import Demonstrator, write_demos
from sequencing.evaluation import cross_validate
from sequencing.features import BASE_FEATURES, FeatureError, FeatureSpec
from sequencing.lattice import LatticeTooLarge
from sequencing.maxent import TrainConfig, TrainingError, log_likelihood, next_task_scores, train
from sequencing.model import Model, ModelFileError
from sequencing.sequencer import SequenceResult, sequence_part
from sequencing.tasks import TaskSet, TaskSetError, check_order, schedulable

__all__ = [
    "BASE_FEATURES",
    "BeamResult",
    "Demonstrator",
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
    "write_demos",
]
