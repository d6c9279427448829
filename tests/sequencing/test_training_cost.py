"""What training leaves out to be quick (issue 30 item 3) must not change what it orders: the
cross-validation report's refits without the posteriors, a step or ranker family without
torch."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
from test_history import _with_ranker

from sequencing import Model, TrainConfig, sequence_part, train
from sequencing.refit import update
from sequencing.simulate import partgen, rules

ROOT = Path(__file__).resolve().parents[2]
QUESTION_RECORDS = ("step_posterior", "ranker_correction")


def _molds(count: int = 4) -> tuple[list, dict[str, list[np.ndarray]]]:
    """Generated molds of 6-9 regions, one curvature-rule demo each (swap noise 0.1)."""
    parts = [
        partgen.layup_mold(np.random.default_rng(50 + k), f"m{k}", n_range=(6, 9))
        for k in range(count)
    ]
    rule = rules.greedy_attribute("curvature")
    demos = {
        ts.part_id: [rules.demonstrate(ts, rule, np.random.default_rng(k), 0.1)]
        for k, ts in enumerate(parts)
    }
    return parts, demos


def _as_ranker(model: Model, parts: list, demos: dict) -> Model:
    """The model with its decoding switched to a ranker fitted on the demos."""
    return Model.from_dict(_with_ranker(model, parts, demos))


def test_a_refit_without_posteriors_orders_as_the_full_refit_and_keeps_none():
    parts, demos = _molds()
    model = train(parts, demos)
    for trained in (model, _as_ranker(model, parts, demos)):
        full = update(trained, parts, demos, ())
        quick = update(trained, parts, demos, (), TrainConfig(posteriors=False))
        decoding = full.training["decoding"]
        if decoding["policy"] == "ranker":
            assert decoding["ranker_correction"] is not None  # what the quick refit leaves out
        assert "posterior" in full.training and "posterior" not in quick.training
        assert not set(QUESTION_RECORDS) & set(quick.training["decoding"])
        kept = {k: v for k, v in decoding.items() if k not in QUESTION_RECORDS}
        assert quick.training["decoding"] == kept
        assert quick.weights == full.weights
        for ts in parts:
            np.testing.assert_array_equal(
                sequence_part(quick, ts).orders[0].order, sequence_part(full, ts).orders[0].order
            )


def test_the_rankers_keys_or_trees_choice_is_made_once_not_per_family_fold(monkeypatch):
    """Three LightGBM fits choose keys or trees alone on all parts (`ranker.keys_help`),
    then one a family fold and one for the final ranker: not the choice's three again in
    every fold (24 fits of a 5-fold training before)."""
    from sequencing import ranker

    fits = []
    booster = ranker._booster
    monkeypatch.setattr(ranker, "_booster", lambda *a: fits.append(1) or booster(*a))
    parts, demos = _molds()
    model = train(parts, demos)
    decoding = model.training["decoding"]
    folds = len(decoding["folds"])
    assert folds == len(parts)
    assert len(fits) == 3 + folds + (decoding["policy"] == "ranker")


_NO_TORCH = """
import sys
import numpy as np
sys.path.insert(0, {tests!r})
from test_training_cost import _molds
from sequencing import TrainConfig
from service.learning.training import train_model
from service.store import TrainingData

parts, demos = _molds()
model = train_model(TrainingData(parts, demos, {{}}), TrainConfig(), cross_validation=True)
print(model.training["decoding"]["policy"], "torch" in sys.modules)
"""


def test_a_step_family_trains_and_cross_validates_without_importing_torch():
    script = _NO_TORCH.format(tests=str(Path(__file__).parent))
    out = subprocess.run(
        [sys.executable, "-c", script], cwd=ROOT, capture_output=True, text=True, check=True
    ).stdout.split()
    assert out[0] in ("steps", "ranker"), out  # no MaxEnt: the plan would need torch
    assert out[1] == "False", out
