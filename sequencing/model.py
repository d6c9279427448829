"""The learned sequencing model and its file format (JSON, so a database can keep it as a blob).

Format version 2 (version 1 files read too: they lack what version 2 adds to
training.decoding), one JSON object:

    format          "cellseq.sequencing.model"
    format_version  2
    created_at      ISO-8601 UTC time of saving
    features        {"names": [...], "layout": [...pair names, ...set names],
                     "config": {"exact_limit": int, "is_samples": int}}
    scaling         {feature name: how it is defined and scaled to [0, 1] per part}
    reward          {"kind": "linear", "weights": {feature name: float}}
                    or {"kind": "mlp", "hidden": H, "parameters": {"w1_pair": [[...]], ...}}
    training        metrics of the training run (log-likelihoods, rounds, estimator, ...)
    data            summary of the training data (parts, task counts, demo counts)
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from sequencing.errors import ModelFileError
from sequencing.features import FeatureError, FeatureSpec, PartFeatures, compile_part, describe
from sequencing.history import HISTORY_FEATURES, HISTORY_NAMES
from sequencing.rewards import LinearReward, LinearWeights, ModelReward
from sequencing.start import start_names
from sequencing.tasks import TaskSet

FORMAT = "cellseq.sequencing.model"
FORMAT_VERSION = 2
READABLE_VERSIONS = (1, 2)  # 2 adds history step weights, the ranker and the start model
HISTORY = set(HISTORY_FEATURES)
# Bounds on what a model file may ask for: past them reading it would take minutes or all
# the memory, not sequence anything better.
MAX_HIDDEN = 4096  # MLP units
MAX_EXACT_LIMIT = 20  # tasks; exact search is exponential in it
MAX_IS_SAMPLES = 1_000_000
# `Model.from_dict`'s checks, whose errors name the file and the field: a field's error, and
# a field of an object (its key, the type it must have, its name).
Fail = Callable[[str, str], ModelFileError]
Get = Callable[[Any, str, type | tuple[type, ...], str], Any]


@dataclass
class Model:
    spec: FeatureSpec
    reward: ModelReward  # a linear model's numpy weights; torch only for an MLP (`rewards`)
    exact_limit: int = 16
    is_samples: int = 512
    training: dict[str, Any] = field(default_factory=dict)
    data: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def linear(cls, weights: dict[str, float], exact_limit: int = 16) -> Model:
        """A linear model with the given weights (e.g. a demonstrator's hidden reward)."""
        spec = FeatureSpec(tuple(weights))
        reward = LinearWeights(len(spec.pair_names), len(spec.set_names))
        reward.set_weights([weights[n] for n in spec.layout])
        return cls(spec=spec, reward=reward, exact_limit=exact_limit)

    def compile(self, taskset: TaskSet) -> PartFeatures:
        return compile_part(taskset, self.spec)

    @property
    def weights(self) -> dict[str, float]:
        """Feature weights by name (linear reward only)."""
        if not isinstance(self.reward, LinearReward):
            raise TypeError("only a linear reward has one weight per feature")
        return dict(zip(self.spec.layout, self.reward.as_numpy().weights.tolist(), strict=True))

    def to_dict(self) -> dict[str, Any]:
        if isinstance(self.reward, LinearReward):
            reward: dict[str, Any] = {"kind": "linear", "weights": self.weights}
        else:
            reward = {
                "kind": "mlp",
                "hidden": int(self.reward.b1.numel()),  # an MLP: its module (torch)
                "parameters": self.reward.state(),
            }
        return {
            "format": FORMAT,
            "format_version": FORMAT_VERSION,
            "created_at": datetime.now(UTC).isoformat(timespec="seconds"),
            "features": {
                "names": list(self.spec.names),
                "layout": list(self.spec.layout),
                "config": {"exact_limit": self.exact_limit, "is_samples": self.is_samples},
            },
            "scaling": {name: describe(name) for name in self.spec.layout},
            "reward": reward,
            "training": self.training,
            "data": self.data,
        }

    def save(self, path: str | Path) -> None:
        Path(path).write_text(json.dumps(self.to_dict(), indent=2) + "\n")

    @classmethod
    def load(cls, path: str | Path) -> Model:
        try:
            text = Path(path).read_text()
        except OSError as exc:
            raise ModelFileError(f"{path}: cannot read model file ({exc})") from exc
        try:
            data = json.loads(text)
        except ValueError as exc:  # bad syntax, or an integer past Python's 4,300 digits
            raise ModelFileError(f"{path}: not JSON ({exc})") from exc
        except RecursionError:
            raise ModelFileError(f"{path}: not a model file (JSON nested too deeply)") from None
        return cls.from_dict(data, source=str(path))

    @classmethod
    def from_dict(cls, data: Any, source: str = "<model>") -> Model:
        def fail(name: str, problem: str) -> ModelFileError:
            return ModelFileError(f"{source}: field {name!r}: {problem}")

        def get(obj: Any, key: str, kind: type | tuple[type, ...], name: str) -> Any:
            if not isinstance(obj, dict) or key not in obj:
                raise fail(name, "missing")
            if not isinstance(obj[key], kind):
                raise fail(name, f"expected {kind}, got {type(obj[key]).__name__}")
            return obj[key]

        if get(data, "format", str, "format") != FORMAT:
            raise fail("format", f"expected {FORMAT!r}, got {data['format']!r}")
        version = get(data, "format_version", int, "format_version")
        if version not in READABLE_VERSIONS:
            raise fail("format_version", f"unsupported version {version} (reads 1 and 2)")
        features = get(data, "features", dict, "features")
        names = get(features, "names", list, "features.names")
        config = get(features, "config", dict, "features.config")
        if not all(isinstance(n, str) for n in names):
            raise fail("features.names", "expected feature names (strings)")
        try:
            spec = FeatureSpec(tuple(names))
        except FeatureError as exc:
            raise fail("features.names", str(exc)) from exc
        reward = _read_reward(get(data, "reward", dict, "reward"), spec, get, fail)
        exact_limit = get(config, "exact_limit", int, "features.config.exact_limit")
        if not 0 <= exact_limit <= MAX_EXACT_LIMIT:  # exact search is exponential in it
            raise fail("features.config.exact_limit", f"expected 0 to {MAX_EXACT_LIMIT}")
        is_samples = get(config, "is_samples", int, "features.config.is_samples")
        if not 1 <= is_samples <= MAX_IS_SAMPLES:
            raise fail("features.config.is_samples", f"expected 1 to {MAX_IS_SAMPLES}")
        training = get(data, "training", dict, "training")
        if training.get("decoding") is not None:
            _check_decoding(training["decoding"], spec, fail)
        return cls(
            spec=spec,
            reward=reward,
            exact_limit=exact_limit,
            is_samples=is_samples,
            training=training,
            data=get(data, "data", dict, "data"),
        )


def _read_reward(
    reward_data: dict[str, Any], spec: FeatureSpec, get: Get, fail: Fail
) -> ModelReward:
    """The reward of a model file's "reward" object, each field checked (`Model.from_dict`'s
    ``get`` and ``fail``): a linear reward as numpy weights, an MLP as its torch module (the
    one model that imports torch to be read)."""
    kind = get(reward_data, "kind", str, "reward.kind")
    n_pair, n_set = len(spec.pair_names), len(spec.set_names)
    if kind == "linear":
        weights = get(reward_data, "weights", dict, "reward.weights")
        missing = [n for n in spec.layout if n not in weights]
        if missing or set(weights) != set(spec.layout):
            raise fail("reward.weights", f"must have one weight per feature {spec.layout}")
        if not all(_finite(weights[n]) for n in spec.layout):
            raise fail("reward.weights", "weights must be finite numbers")
        linear = LinearWeights(n_pair, n_set)
        linear.set_weights([float(weights[n]) for n in spec.layout])
        return linear
    if kind == "mlp":
        from sequencing.trainable import MLPReward, load_state

        hidden = get(reward_data, "hidden", int, "reward.hidden")
        if not 1 <= hidden <= MAX_HIDDEN:
            raise fail("reward.hidden", f"expected 1 to {MAX_HIDDEN} units, got {hidden}")
        mlp = MLPReward(n_pair, n_set, hidden)
        params = get(reward_data, "parameters", dict, "reward.parameters")
        try:
            load_state(mlp, params)
        except (TypeError, ValueError, OverflowError, RuntimeError) as exc:
            raise fail("reward.parameters", str(exc)) from exc
        return mlp
    raise fail("reward.kind", f"expected 'linear' or 'mlp', got {kind!r}")


def _check_decoding(decoding: Any, spec: FeatureSpec, fail: Fail) -> None:
    """training.decoding (`sequencing.decoding`): a policy, and the step weights, ranker and
    start model the sequencer uses where they are given."""
    policies = ("plan", "steps", "ranker")
    if not isinstance(decoding, dict) or decoding.get("policy") not in policies:
        raise fail("training.decoding.policy", f"expected one of {policies}")
    weights = decoding.get("step_weights")
    if weights is not None or decoding["policy"] == "steps":
        field = "training.decoding.step_weights"
        layout = set(spec.layout)
        if not isinstance(weights, dict) or not layout <= set(weights) <= layout | HISTORY:
            raise fail(field, f"must have one weight per feature {spec.layout} (and history)")
        if not all(_finite(w) for w in weights.values()):
            raise fail(field, "weights must be finite numbers")
    plan = decoding.get("plan_weights")
    if plan is not None and (
        not isinstance(plan, dict)
        or set(plan) != set(spec.layout)
        or not all(_finite(w) for w in plan.values())
    ):
        raise fail("training.decoding.plan_weights", f"expected a finite weight per {spec.layout}")
    if weights is not None:
        columns = [*spec.layout, *(n for n in HISTORY_NAMES if n in weights)]
        if decoding.get("step_posterior") is not None:
            _check_step_posterior(decoding["step_posterior"], columns, fail)
        if decoding.get("step_offsets") is not None:
            _check_offsets(decoding["step_offsets"], columns, fail)
    else:
        for name in ("step_posterior", "step_offsets"):
            if decoding.get(name) is not None:
                raise fail(f"training.decoding.{name}", "given without step_weights")
    if decoding.get("start") is not None:
        _check_start(decoding["start"], fail)
    if decoding.get("answered") is not None:
        from sequencing.answered import check_answered

        check_answered(decoding["answered"], fail)
    if decoding.get("ranker") is not None or decoding["policy"] == "ranker":
        _check_ranker(decoding.get("ranker"), fail)
    if decoding.get("ranker_correction") is not None:
        ranker = decoding.get("ranker") or {}
        columns = [
            *FeatureSpec(tuple(ranker.get("features", ()))).layout,
            *ranker.get("history", ()),
        ]
        _check_correction(decoding["ranker_correction"], columns, fail)


def _check_correction(
    correction: Any, columns: list[str], fail: Fail,
    field: str = "training.decoding.ranker_correction",
) -> None:  # fmt: skip
    """training.decoding.ranker_correction (`sequencing.correction`): two positive
    temperatures, finite weights over the ranker's columns in their order, their square
    precision; each answered part's own the same, with its fingerprint."""
    if not isinstance(correction, dict):
        raise fail(field, "expected temperatures, weights, precision and preference_weight")
    temperatures, weights = correction.get("temperatures"), correction.get("weights")
    if (
        not isinstance(temperatures, list)
        or len(temperatures) != 2
        or not all(_finite(t) and t > 0 for t in temperatures)
    ):
        raise fail(f"{field}.temperatures", "expected two positive numbers (keys, trees)")
    if not isinstance(weights, dict) or not all(_finite(w) for w in weights.values()):
        raise fail(f"{field}.weights", "expected finite weights by feature name")
    if list(weights) != columns:
        raise fail(f"{field}.weights", f"expected one weight per ranker column, in order {columns}")
    _check_square(correction.get("precision"), len(weights), f"{field}.precision", fail)
    if not _finite(correction.get("preference_weight")):
        raise fail(f"{field}.preference_weight", "expected a number")
    parts = correction.get("parts")
    if parts is not None and field.endswith("ranker_correction"):
        if not isinstance(parts, dict):
            raise fail(f"{field}.parts", "expected each answered part's correction by part id")
        for part_id, record in parts.items():
            if not isinstance(record, dict) or not isinstance(record.get("fingerprint"), str):
                raise fail(f"{field}.parts.{part_id}.fingerprint", "expected the part's hash")
            _check_correction(record, columns, fail, f"{field}.parts.{part_id}")


def _check_square(matrix: Any, size: int, field: str, fail: Fail) -> None:
    """A size × size matrix of finite numbers (a stored Laplace precision)."""
    if (
        not isinstance(matrix, list)
        or len(matrix) != size
        or not all(
            isinstance(row, list) and len(row) == size and all(_finite(v) for v in row)
            for row in matrix
        )
    ):
        raise fail(field, f"expected a {size} x {size} matrix of finite numbers")


def _check_step_posterior(posterior: Any, columns: list[str], fail: Fail) -> None:
    """training.decoding.step_posterior (`offsets.shared_record`): the step model's columns
    it is over, its square precision, and the answers' rationality."""
    field = "training.decoding.step_posterior"
    if not isinstance(posterior, dict):
        raise fail(field, "expected names, precision and rationality")
    names = posterior.get("names")
    if not isinstance(names, list) or not all(isinstance(n, str) and n in columns for n in names):
        raise fail(f"{field}.names", f"expected step model columns among {columns}")
    _check_square(posterior.get("precision"), len(names), f"{field}.precision", fail)
    beta: Any = posterior.get("rationality")
    if not _finite(beta) or beta <= 0:
        raise fail(f"{field}.rationality", "expected a positive number")


def _check_offsets(offsets: Any, columns: list[str], fail: Fail) -> None:
    """training.decoding.step_offsets (`offsets.PartOffset.record`): per answered part its
    fingerprint, finite offsets of step model columns, its weight and square precision."""
    field = "training.decoding.step_offsets"
    if not isinstance(offsets, dict):
        raise fail(field, "expected each answered part's offset by part id")
    for part_id, record in offsets.items():
        at = f"{field}.{part_id}"
        if not isinstance(record, dict):
            raise fail(at, "expected fingerprint, weights, preference_weight and precision")
        if not isinstance(record.get("fingerprint"), str):
            raise fail(f"{at}.fingerprint", "expected the part's hash (a string)")
        weights = record.get("weights")
        if (
            not isinstance(weights, dict)
            or not set(weights) <= set(columns)
            or not all(_finite(w) for w in weights.values())
        ):
            raise fail(f"{at}.weights", f"expected finite offsets of columns among {columns}")
        _check_square(record.get("precision"), len(weights), f"{at}.precision", fail)
        if not _finite(record.get("preference_weight")):
            raise fail(f"{at}.preference_weight", "expected a number")


def _check_start(start: Any, fail: Fail) -> None:
    """training.decoding.start (`sequencing.start`): first-task features, finite weights
    over the columns built from them."""
    first = start.get("first") if isinstance(start, dict) else None
    if not isinstance(first, list) or not all(
        isinstance(n, str) and n.startswith("first:") for n in first
    ):
        raise fail("training.decoding.start.first", "expected first:<quantity> feature names")
    try:
        FeatureSpec(tuple(first))
    except FeatureError as exc:
        raise fail("training.decoding.start.first", str(exc)) from exc
    weights = start.get("weights")
    if not isinstance(weights, dict) or not set(weights) <= set(start_names(first)):
        raise fail("training.decoding.start.weights", "expected weights of start columns")
    if not all(_finite(w) for w in weights.values()):
        raise fail("training.decoding.start.weights", "weights must be finite numbers")


def _check_ranker(ranker: Any, fail: Fail) -> None:
    """training.decoding.ranker: LightGBM's model text over named candidate columns."""
    if not isinstance(ranker, dict):
        raise fail("training.decoding.ranker", "expected the ranker (model, features, history)")
    names, history, text = ranker.get("features"), ranker.get("history"), ranker.get("model")
    if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
        raise fail("training.decoding.ranker.features", "expected feature names")
    try:
        FeatureSpec(tuple(names))
    except FeatureError as exc:
        raise fail("training.decoding.ranker.features", str(exc)) from exc
    if not isinstance(history, list) or not set(history) <= HISTORY:
        raise fail("training.decoding.ranker.history", f"expected names among {sorted(HISTORY)}")
    if not isinstance(text, str):
        raise fail("training.decoding.ranker.model", "expected LightGBM's model text")
    from sequencing.ranker import load_ranker

    try:
        booster = load_ranker(text)
    except ValueError as exc:
        raise fail("training.decoding.ranker.model", str(exc)) from exc
    if booster.num_feature() != len(names) + len(history) + 1:
        raise fail("training.decoding.ranker.model", "its columns do not match the features")


def _finite(value: Any) -> bool:
    """A number (not a bool) that converts to a finite float."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        return False
    try:
        return math.isfinite(float(value))
    except OverflowError:  # an int beyond any float
        return False
