import datetime

from google.longrunning import operations_pb2 as _operations_pb2
from google.protobuf import duration_pb2 as _duration_pb2
from google.protobuf import timestamp_pb2 as _timestamp_pb2
from google.protobuf.internal import containers as _containers
from google.protobuf.internal import enum_type_wrapper as _enum_type_wrapper
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from collections.abc import Iterable as _Iterable, Mapping as _Mapping
from typing import ClassVar as _ClassVar, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class ResultCode(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    RESULT_CODE_UNSPECIFIED: _ClassVar[ResultCode]
    RESULT_CODE_SUCCESS: _ClassVar[ResultCode]
    RESULT_CODE_PLANNING_FAILED: _ClassVar[ResultCode]
    RESULT_CODE_INVALID_MOTION_PLAN: _ClassVar[ResultCode]
    RESULT_CODE_TIMED_OUT: _ClassVar[ResultCode]
    RESULT_CODE_START_STATE_IN_COLLISION: _ClassVar[ResultCode]
    RESULT_CODE_GOAL_IN_COLLISION: _ClassVar[ResultCode]
    RESULT_CODE_START_STATE_INVALID: _ClassVar[ResultCode]
    RESULT_CODE_GOAL_STATE_INVALID: _ClassVar[ResultCode]
    RESULT_CODE_NO_IK_SOLUTION: _ClassVar[ResultCode]
    RESULT_CODE_INVALID_REQUEST: _ClassVar[ResultCode]

class SegmentKind(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    SEGMENT_KIND_UNSPECIFIED: _ClassVar[SegmentKind]
    SEGMENT_KIND_TRANSIT: _ClassVar[SegmentKind]
    SEGMENT_KIND_APPROACH: _ClassVar[SegmentKind]
    SEGMENT_KIND_RETREAT: _ClassVar[SegmentKind]
    SEGMENT_KIND_TOOL_CHANGE: _ClassVar[SegmentKind]
    SEGMENT_KIND_VIEW: _ClassVar[SegmentKind]

class QuestionStrategy(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    QUESTION_STRATEGY_UNSPECIFIED: _ClassVar[QuestionStrategy]
    QUESTION_STRATEGY_ACTIVE: _ClassVar[QuestionStrategy]
    QUESTION_STRATEGY_RANDOM: _ClassVar[QuestionStrategy]

class WorldModel(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    WORLD_MODEL_UNSPECIFIED: _ClassVar[WorldModel]
    WORLD_MODEL_OBSERVED: _ClassVar[WorldModel]
    WORLD_MODEL_CAD: _ClassVar[WorldModel]

class UnknownSpacePolicy(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    UNKNOWN_SPACE_POLICY_UNSPECIFIED: _ClassVar[UnknownSpacePolicy]
    UNKNOWN_SPACE_POLICY_CONSERVATIVE: _ClassVar[UnknownSpacePolicy]
    UNKNOWN_SPACE_POLICY_OPTIMISTIC: _ClassVar[UnknownSpacePolicy]

class Stage(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    STAGE_UNSPECIFIED: _ClassVar[Stage]
    STAGE_SEQUENCING: _ClassVar[Stage]
    STAGE_PLANNING: _ClassVar[Stage]
    STAGE_TIMING: _ClassVar[Stage]
    STAGE_VALIDATION: _ClassVar[Stage]
    STAGE_LOADING: _ClassVar[Stage]
    STAGE_TRAINING: _ClassVar[Stage]
    STAGE_CROSS_VALIDATION: _ClassVar[Stage]
    STAGE_STORING: _ClassVar[Stage]

class OperationState(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    OPERATION_STATE_UNSPECIFIED: _ClassVar[OperationState]
    OPERATION_STATE_QUEUED: _ClassVar[OperationState]
    OPERATION_STATE_RUNNING: _ClassVar[OperationState]
    OPERATION_STATE_SUCCEEDED: _ClassVar[OperationState]
    OPERATION_STATE_FAILED: _ClassVar[OperationState]
    OPERATION_STATE_CANCELLED: _ClassVar[OperationState]
RESULT_CODE_UNSPECIFIED: ResultCode
RESULT_CODE_SUCCESS: ResultCode
RESULT_CODE_PLANNING_FAILED: ResultCode
RESULT_CODE_INVALID_MOTION_PLAN: ResultCode
RESULT_CODE_TIMED_OUT: ResultCode
RESULT_CODE_START_STATE_IN_COLLISION: ResultCode
RESULT_CODE_GOAL_IN_COLLISION: ResultCode
RESULT_CODE_START_STATE_INVALID: ResultCode
RESULT_CODE_GOAL_STATE_INVALID: ResultCode
RESULT_CODE_NO_IK_SOLUTION: ResultCode
RESULT_CODE_INVALID_REQUEST: ResultCode
SEGMENT_KIND_UNSPECIFIED: SegmentKind
SEGMENT_KIND_TRANSIT: SegmentKind
SEGMENT_KIND_APPROACH: SegmentKind
SEGMENT_KIND_RETREAT: SegmentKind
SEGMENT_KIND_TOOL_CHANGE: SegmentKind
SEGMENT_KIND_VIEW: SegmentKind
QUESTION_STRATEGY_UNSPECIFIED: QuestionStrategy
QUESTION_STRATEGY_ACTIVE: QuestionStrategy
QUESTION_STRATEGY_RANDOM: QuestionStrategy
WORLD_MODEL_UNSPECIFIED: WorldModel
WORLD_MODEL_OBSERVED: WorldModel
WORLD_MODEL_CAD: WorldModel
UNKNOWN_SPACE_POLICY_UNSPECIFIED: UnknownSpacePolicy
UNKNOWN_SPACE_POLICY_CONSERVATIVE: UnknownSpacePolicy
UNKNOWN_SPACE_POLICY_OPTIMISTIC: UnknownSpacePolicy
STAGE_UNSPECIFIED: Stage
STAGE_SEQUENCING: Stage
STAGE_PLANNING: Stage
STAGE_TIMING: Stage
STAGE_VALIDATION: Stage
STAGE_LOADING: Stage
STAGE_TRAINING: Stage
STAGE_CROSS_VALIDATION: Stage
STAGE_STORING: Stage
OPERATION_STATE_UNSPECIFIED: OperationState
OPERATION_STATE_QUEUED: OperationState
OPERATION_STATE_RUNNING: OperationState
OPERATION_STATE_SUCCEEDED: OperationState
OPERATION_STATE_FAILED: OperationState
OPERATION_STATE_CANCELLED: OperationState

class CellSource(_message.Message):
    __slots__ = ("path", "yaml")
    PATH_FIELD_NUMBER: _ClassVar[int]
    YAML_FIELD_NUMBER: _ClassVar[int]
    path: str
    yaml: str
    def __init__(self, path: _Optional[str] = ..., yaml: _Optional[str] = ...) -> None: ...

class PartSource(_message.Message):
    __slots__ = ("path", "yaml", "stored_id")
    PATH_FIELD_NUMBER: _ClassVar[int]
    YAML_FIELD_NUMBER: _ClassVar[int]
    STORED_ID_FIELD_NUMBER: _ClassVar[int]
    path: str
    yaml: str
    stored_id: str
    def __init__(self, path: _Optional[str] = ..., yaml: _Optional[str] = ..., stored_id: _Optional[str] = ...) -> None: ...

class ModelSource(_message.Message):
    __slots__ = ("path", "ref")
    PATH_FIELD_NUMBER: _ClassVar[int]
    REF_FIELD_NUMBER: _ClassVar[int]
    path: str
    ref: str
    def __init__(self, path: _Optional[str] = ..., ref: _Optional[str] = ...) -> None: ...

class PlanningOptions(_message.Message):
    __slots__ = ("planner_id", "time_limit", "velocity_scaling", "acceleration_scaling", "seed", "range", "goal_bias", "intermediate_states", "simplify", "simplify_time", "resolution")
    PLANNER_ID_FIELD_NUMBER: _ClassVar[int]
    TIME_LIMIT_FIELD_NUMBER: _ClassVar[int]
    VELOCITY_SCALING_FIELD_NUMBER: _ClassVar[int]
    ACCELERATION_SCALING_FIELD_NUMBER: _ClassVar[int]
    SEED_FIELD_NUMBER: _ClassVar[int]
    RANGE_FIELD_NUMBER: _ClassVar[int]
    GOAL_BIAS_FIELD_NUMBER: _ClassVar[int]
    INTERMEDIATE_STATES_FIELD_NUMBER: _ClassVar[int]
    SIMPLIFY_FIELD_NUMBER: _ClassVar[int]
    SIMPLIFY_TIME_FIELD_NUMBER: _ClassVar[int]
    RESOLUTION_FIELD_NUMBER: _ClassVar[int]
    planner_id: str
    time_limit: float
    velocity_scaling: float
    acceleration_scaling: float
    seed: int
    range: float
    goal_bias: float
    intermediate_states: bool
    simplify: bool
    simplify_time: float
    resolution: float
    def __init__(self, planner_id: _Optional[str] = ..., time_limit: _Optional[float] = ..., velocity_scaling: _Optional[float] = ..., acceleration_scaling: _Optional[float] = ..., seed: _Optional[int] = ..., range: _Optional[float] = ..., goal_bias: _Optional[float] = ..., intermediate_states: _Optional[bool] = ..., simplify: _Optional[bool] = ..., simplify_time: _Optional[float] = ..., resolution: _Optional[float] = ...) -> None: ...

class SequencingOptions(_message.Message):
    __slots__ = ("beam_width", "top_k")
    BEAM_WIDTH_FIELD_NUMBER: _ClassVar[int]
    TOP_K_FIELD_NUMBER: _ClassVar[int]
    beam_width: int
    top_k: int
    def __init__(self, beam_width: _Optional[int] = ..., top_k: _Optional[int] = ...) -> None: ...

class JointTrajectoryPoint(_message.Message):
    __slots__ = ("positions", "velocities", "accelerations", "time_from_start")
    POSITIONS_FIELD_NUMBER: _ClassVar[int]
    VELOCITIES_FIELD_NUMBER: _ClassVar[int]
    ACCELERATIONS_FIELD_NUMBER: _ClassVar[int]
    TIME_FROM_START_FIELD_NUMBER: _ClassVar[int]
    positions: _containers.RepeatedScalarFieldContainer[float]
    velocities: _containers.RepeatedScalarFieldContainer[float]
    accelerations: _containers.RepeatedScalarFieldContainer[float]
    time_from_start: _duration_pb2.Duration
    def __init__(self, positions: _Optional[_Iterable[float]] = ..., velocities: _Optional[_Iterable[float]] = ..., accelerations: _Optional[_Iterable[float]] = ..., time_from_start: _Optional[_Union[datetime.timedelta, _duration_pb2.Duration, _Mapping]] = ...) -> None: ...

class JointTrajectory(_message.Message):
    __slots__ = ("joint_names", "points")
    JOINT_NAMES_FIELD_NUMBER: _ClassVar[int]
    POINTS_FIELD_NUMBER: _ClassVar[int]
    joint_names: _containers.RepeatedScalarFieldContainer[str]
    points: _containers.RepeatedCompositeFieldContainer[JointTrajectoryPoint]
    def __init__(self, joint_names: _Optional[_Iterable[str]] = ..., points: _Optional[_Iterable[_Union[JointTrajectoryPoint, _Mapping]]] = ...) -> None: ...

class Segment(_message.Message):
    __slots__ = ("kind", "start", "end", "tool", "planner", "trajectory", "planning_seconds", "timing_seconds")
    KIND_FIELD_NUMBER: _ClassVar[int]
    START_FIELD_NUMBER: _ClassVar[int]
    END_FIELD_NUMBER: _ClassVar[int]
    TOOL_FIELD_NUMBER: _ClassVar[int]
    PLANNER_FIELD_NUMBER: _ClassVar[int]
    TRAJECTORY_FIELD_NUMBER: _ClassVar[int]
    PLANNING_SECONDS_FIELD_NUMBER: _ClassVar[int]
    TIMING_SECONDS_FIELD_NUMBER: _ClassVar[int]
    kind: SegmentKind
    start: str
    end: str
    tool: str
    planner: str
    trajectory: JointTrajectory
    planning_seconds: float
    timing_seconds: float
    def __init__(self, kind: _Optional[_Union[SegmentKind, str]] = ..., start: _Optional[str] = ..., end: _Optional[str] = ..., tool: _Optional[str] = ..., planner: _Optional[str] = ..., trajectory: _Optional[_Union[JointTrajectory, _Mapping]] = ..., planning_seconds: _Optional[float] = ..., timing_seconds: _Optional[float] = ...) -> None: ...

class StageTiming(_message.Message):
    __slots__ = ("stage", "seconds")
    STAGE_FIELD_NUMBER: _ClassVar[int]
    SECONDS_FIELD_NUMBER: _ClassVar[int]
    stage: str
    seconds: float
    def __init__(self, stage: _Optional[str] = ..., seconds: _Optional[float] = ...) -> None: ...

class IngestDemosRequest(_message.Message):
    __slots__ = ("demos_jsonl", "part_yamls", "dry_run", "skip_invalid", "meshes")
    DEMOS_JSONL_FIELD_NUMBER: _ClassVar[int]
    PART_YAMLS_FIELD_NUMBER: _ClassVar[int]
    DRY_RUN_FIELD_NUMBER: _ClassVar[int]
    SKIP_INVALID_FIELD_NUMBER: _ClassVar[int]
    MESHES_FIELD_NUMBER: _ClassVar[int]
    demos_jsonl: str
    part_yamls: _containers.RepeatedScalarFieldContainer[str]
    dry_run: bool
    skip_invalid: bool
    meshes: _containers.RepeatedCompositeFieldContainer[MeshFile]
    def __init__(self, demos_jsonl: _Optional[str] = ..., part_yamls: _Optional[_Iterable[str]] = ..., dry_run: _Optional[bool] = ..., skip_invalid: _Optional[bool] = ..., meshes: _Optional[_Iterable[_Union[MeshFile, _Mapping]]] = ...) -> None: ...

class MeshFile(_message.Message):
    __slots__ = ("name", "data")
    NAME_FIELD_NUMBER: _ClassVar[int]
    DATA_FIELD_NUMBER: _ClassVar[int]
    name: str
    data: bytes
    def __init__(self, name: _Optional[str] = ..., data: _Optional[bytes] = ...) -> None: ...

class IngestDemosResponse(_message.Message):
    __slots__ = ("lines", "stored", "duplicates", "invalid", "parts_added", "report_json")
    LINES_FIELD_NUMBER: _ClassVar[int]
    STORED_FIELD_NUMBER: _ClassVar[int]
    DUPLICATES_FIELD_NUMBER: _ClassVar[int]
    INVALID_FIELD_NUMBER: _ClassVar[int]
    PARTS_ADDED_FIELD_NUMBER: _ClassVar[int]
    REPORT_JSON_FIELD_NUMBER: _ClassVar[int]
    lines: int
    stored: int
    duplicates: int
    invalid: int
    parts_added: _containers.RepeatedScalarFieldContainer[str]
    report_json: str
    def __init__(self, lines: _Optional[int] = ..., stored: _Optional[int] = ..., duplicates: _Optional[int] = ..., invalid: _Optional[int] = ..., parts_added: _Optional[_Iterable[str]] = ..., report_json: _Optional[str] = ...) -> None: ...

class TrainRequest(_message.Message):
    __slots__ = ("name", "part_ids", "reward", "features", "seed", "cross_validation", "request_id")
    NAME_FIELD_NUMBER: _ClassVar[int]
    PART_IDS_FIELD_NUMBER: _ClassVar[int]
    REWARD_FIELD_NUMBER: _ClassVar[int]
    FEATURES_FIELD_NUMBER: _ClassVar[int]
    SEED_FIELD_NUMBER: _ClassVar[int]
    CROSS_VALIDATION_FIELD_NUMBER: _ClassVar[int]
    REQUEST_ID_FIELD_NUMBER: _ClassVar[int]
    name: str
    part_ids: _containers.RepeatedScalarFieldContainer[str]
    reward: str
    features: _containers.RepeatedScalarFieldContainer[str]
    seed: int
    cross_validation: bool
    request_id: str
    def __init__(self, name: _Optional[str] = ..., part_ids: _Optional[_Iterable[str]] = ..., reward: _Optional[str] = ..., features: _Optional[_Iterable[str]] = ..., seed: _Optional[int] = ..., cross_validation: _Optional[bool] = ..., request_id: _Optional[str] = ...) -> None: ...

class TrainResponse(_message.Message):
    __slots__ = ("model", "training_json", "weights")
    class WeightsEntry(_message.Message):
        __slots__ = ("key", "value")
        KEY_FIELD_NUMBER: _ClassVar[int]
        VALUE_FIELD_NUMBER: _ClassVar[int]
        key: str
        value: float
        def __init__(self, key: _Optional[str] = ..., value: _Optional[float] = ...) -> None: ...
    MODEL_FIELD_NUMBER: _ClassVar[int]
    TRAINING_JSON_FIELD_NUMBER: _ClassVar[int]
    WEIGHTS_FIELD_NUMBER: _ClassVar[int]
    model: Model
    training_json: str
    weights: _containers.ScalarMap[str, float]
    def __init__(self, model: _Optional[_Union[Model, _Mapping]] = ..., training_json: _Optional[str] = ..., weights: _Optional[_Mapping[str, float]] = ...) -> None: ...

class Model(_message.Message):
    __slots__ = ("name", "version", "ref", "created_at", "reward", "features", "train_demos", "validation_log_likelihood")
    NAME_FIELD_NUMBER: _ClassVar[int]
    VERSION_FIELD_NUMBER: _ClassVar[int]
    REF_FIELD_NUMBER: _ClassVar[int]
    CREATED_AT_FIELD_NUMBER: _ClassVar[int]
    REWARD_FIELD_NUMBER: _ClassVar[int]
    FEATURES_FIELD_NUMBER: _ClassVar[int]
    TRAIN_DEMOS_FIELD_NUMBER: _ClassVar[int]
    VALIDATION_LOG_LIKELIHOOD_FIELD_NUMBER: _ClassVar[int]
    name: str
    version: int
    ref: str
    created_at: str
    reward: str
    features: _containers.RepeatedScalarFieldContainer[str]
    train_demos: int
    validation_log_likelihood: float
    def __init__(self, name: _Optional[str] = ..., version: _Optional[int] = ..., ref: _Optional[str] = ..., created_at: _Optional[str] = ..., reward: _Optional[str] = ..., features: _Optional[_Iterable[str]] = ..., train_demos: _Optional[int] = ..., validation_log_likelihood: _Optional[float] = ...) -> None: ...

class ListModelsRequest(_message.Message):
    __slots__ = ()
    def __init__(self) -> None: ...

class ListModelsResponse(_message.Message):
    __slots__ = ("models",)
    MODELS_FIELD_NUMBER: _ClassVar[int]
    models: _containers.RepeatedCompositeFieldContainer[Model]
    def __init__(self, models: _Optional[_Iterable[_Union[Model, _Mapping]]] = ...) -> None: ...

class PlanSequenceRequest(_message.Message):
    __slots__ = ("part", "model", "options", "decoding", "allow_missing_features")
    PART_FIELD_NUMBER: _ClassVar[int]
    MODEL_FIELD_NUMBER: _ClassVar[int]
    OPTIONS_FIELD_NUMBER: _ClassVar[int]
    DECODING_FIELD_NUMBER: _ClassVar[int]
    ALLOW_MISSING_FEATURES_FIELD_NUMBER: _ClassVar[int]
    part: PartSource
    model: ModelSource
    options: SequencingOptions
    decoding: str
    allow_missing_features: bool
    def __init__(self, part: _Optional[_Union[PartSource, _Mapping]] = ..., model: _Optional[_Union[ModelSource, _Mapping]] = ..., options: _Optional[_Union[SequencingOptions, _Mapping]] = ..., decoding: _Optional[str] = ..., allow_missing_features: _Optional[bool] = ...) -> None: ...

class ScoredOrder(_message.Message):
    __slots__ = ("task_ids", "reward")
    TASK_IDS_FIELD_NUMBER: _ClassVar[int]
    REWARD_FIELD_NUMBER: _ClassVar[int]
    task_ids: _containers.RepeatedScalarFieldContainer[str]
    reward: float
    def __init__(self, task_ids: _Optional[_Iterable[str]] = ..., reward: _Optional[float] = ...) -> None: ...

class PlanSequenceResponse(_message.Message):
    __slots__ = ("result_code", "orders", "unreachable", "timings", "method", "chosen", "gap_bound", "explanation")
    RESULT_CODE_FIELD_NUMBER: _ClassVar[int]
    ORDERS_FIELD_NUMBER: _ClassVar[int]
    UNREACHABLE_FIELD_NUMBER: _ClassVar[int]
    TIMINGS_FIELD_NUMBER: _ClassVar[int]
    METHOD_FIELD_NUMBER: _ClassVar[int]
    CHOSEN_FIELD_NUMBER: _ClassVar[int]
    GAP_BOUND_FIELD_NUMBER: _ClassVar[int]
    EXPLANATION_FIELD_NUMBER: _ClassVar[int]
    result_code: ResultCode
    orders: _containers.RepeatedCompositeFieldContainer[ScoredOrder]
    unreachable: _containers.RepeatedScalarFieldContainer[str]
    timings: _containers.RepeatedCompositeFieldContainer[StageTiming]
    method: str
    chosen: int
    gap_bound: float
    explanation: str
    def __init__(self, result_code: _Optional[_Union[ResultCode, str]] = ..., orders: _Optional[_Iterable[_Union[ScoredOrder, _Mapping]]] = ..., unreachable: _Optional[_Iterable[str]] = ..., timings: _Optional[_Iterable[_Union[StageTiming, _Mapping]]] = ..., method: _Optional[str] = ..., chosen: _Optional[int] = ..., gap_bound: _Optional[float] = ..., explanation: _Optional[str] = ...) -> None: ...

class ProposeOrdersRequest(_message.Message):
    __slots__ = ("part", "model", "count", "min_distance", "seed")
    PART_FIELD_NUMBER: _ClassVar[int]
    MODEL_FIELD_NUMBER: _ClassVar[int]
    COUNT_FIELD_NUMBER: _ClassVar[int]
    MIN_DISTANCE_FIELD_NUMBER: _ClassVar[int]
    SEED_FIELD_NUMBER: _ClassVar[int]
    part: PartSource
    model: ModelSource
    count: int
    min_distance: float
    seed: int
    def __init__(self, part: _Optional[_Union[PartSource, _Mapping]] = ..., model: _Optional[_Union[ModelSource, _Mapping]] = ..., count: _Optional[int] = ..., min_distance: _Optional[float] = ..., seed: _Optional[int] = ...) -> None: ...

class FeatureContribution(_message.Message):
    __slots__ = ("feature", "value")
    FEATURE_FIELD_NUMBER: _ClassVar[int]
    VALUE_FIELD_NUMBER: _ClassVar[int]
    feature: str
    value: float
    def __init__(self, feature: _Optional[str] = ..., value: _Optional[float] = ...) -> None: ...

class ProposedOrder(_message.Message):
    __slots__ = ("task_ids", "reward", "contributions")
    TASK_IDS_FIELD_NUMBER: _ClassVar[int]
    REWARD_FIELD_NUMBER: _ClassVar[int]
    CONTRIBUTIONS_FIELD_NUMBER: _ClassVar[int]
    task_ids: _containers.RepeatedScalarFieldContainer[str]
    reward: float
    contributions: _containers.RepeatedCompositeFieldContainer[FeatureContribution]
    def __init__(self, task_ids: _Optional[_Iterable[str]] = ..., reward: _Optional[float] = ..., contributions: _Optional[_Iterable[_Union[FeatureContribution, _Mapping]]] = ...) -> None: ...

class ProposeOrdersResponse(_message.Message):
    __slots__ = ("part_id", "orders", "timings")
    PART_ID_FIELD_NUMBER: _ClassVar[int]
    ORDERS_FIELD_NUMBER: _ClassVar[int]
    TIMINGS_FIELD_NUMBER: _ClassVar[int]
    part_id: str
    orders: _containers.RepeatedCompositeFieldContainer[ProposedOrder]
    timings: _containers.RepeatedCompositeFieldContainer[StageTiming]
    def __init__(self, part_id: _Optional[str] = ..., orders: _Optional[_Iterable[_Union[ProposedOrder, _Mapping]]] = ..., timings: _Optional[_Iterable[_Union[StageTiming, _Mapping]]] = ...) -> None: ...

class AskPreferenceRequest(_message.Message):
    __slots__ = ("part", "model", "strategy", "seed", "orders")
    PART_FIELD_NUMBER: _ClassVar[int]
    MODEL_FIELD_NUMBER: _ClassVar[int]
    STRATEGY_FIELD_NUMBER: _ClassVar[int]
    SEED_FIELD_NUMBER: _ClassVar[int]
    ORDERS_FIELD_NUMBER: _ClassVar[int]
    part: PartSource
    model: ModelSource
    strategy: QuestionStrategy
    seed: int
    orders: int
    def __init__(self, part: _Optional[_Union[PartSource, _Mapping]] = ..., model: _Optional[_Union[ModelSource, _Mapping]] = ..., strategy: _Optional[_Union[QuestionStrategy, str]] = ..., seed: _Optional[int] = ..., orders: _Optional[int] = ...) -> None: ...

class Question(_message.Message):
    __slots__ = ("part_id", "orders", "information", "p_first", "strategy")
    PART_ID_FIELD_NUMBER: _ClassVar[int]
    ORDERS_FIELD_NUMBER: _ClassVar[int]
    INFORMATION_FIELD_NUMBER: _ClassVar[int]
    P_FIRST_FIELD_NUMBER: _ClassVar[int]
    STRATEGY_FIELD_NUMBER: _ClassVar[int]
    part_id: str
    orders: _containers.RepeatedCompositeFieldContainer[ProposedOrder]
    information: float
    p_first: float
    strategy: QuestionStrategy
    def __init__(self, part_id: _Optional[str] = ..., orders: _Optional[_Iterable[_Union[ProposedOrder, _Mapping]]] = ..., information: _Optional[float] = ..., p_first: _Optional[float] = ..., strategy: _Optional[_Union[QuestionStrategy, str]] = ...) -> None: ...

class AskPreferenceResponse(_message.Message):
    __slots__ = ("question", "timings")
    QUESTION_FIELD_NUMBER: _ClassVar[int]
    TIMINGS_FIELD_NUMBER: _ClassVar[int]
    question: Question
    timings: _containers.RepeatedCompositeFieldContainer[StageTiming]
    def __init__(self, question: _Optional[_Union[Question, _Mapping]] = ..., timings: _Optional[_Iterable[_Union[StageTiming, _Mapping]]] = ...) -> None: ...

class TaskOrder(_message.Message):
    __slots__ = ("task_ids",)
    TASK_IDS_FIELD_NUMBER: _ClassVar[int]
    task_ids: _containers.RepeatedScalarFieldContainer[str]
    def __init__(self, task_ids: _Optional[_Iterable[str]] = ...) -> None: ...

class SubmitPreferenceRequest(_message.Message):
    __slots__ = ("part_id", "orders", "ranking", "reviewer", "comment", "record_time", "model_ref", "strategy", "seed", "next_orders", "correction")
    PART_ID_FIELD_NUMBER: _ClassVar[int]
    ORDERS_FIELD_NUMBER: _ClassVar[int]
    RANKING_FIELD_NUMBER: _ClassVar[int]
    REVIEWER_FIELD_NUMBER: _ClassVar[int]
    COMMENT_FIELD_NUMBER: _ClassVar[int]
    RECORD_TIME_FIELD_NUMBER: _ClassVar[int]
    MODEL_REF_FIELD_NUMBER: _ClassVar[int]
    STRATEGY_FIELD_NUMBER: _ClassVar[int]
    SEED_FIELD_NUMBER: _ClassVar[int]
    NEXT_ORDERS_FIELD_NUMBER: _ClassVar[int]
    CORRECTION_FIELD_NUMBER: _ClassVar[int]
    part_id: str
    orders: _containers.RepeatedCompositeFieldContainer[TaskOrder]
    ranking: _containers.RepeatedScalarFieldContainer[int]
    reviewer: str
    comment: str
    record_time: _timestamp_pb2.Timestamp
    model_ref: str
    strategy: QuestionStrategy
    seed: int
    next_orders: int
    correction: Correction
    def __init__(self, part_id: _Optional[str] = ..., orders: _Optional[_Iterable[_Union[TaskOrder, _Mapping]]] = ..., ranking: _Optional[_Iterable[int]] = ..., reviewer: _Optional[str] = ..., comment: _Optional[str] = ..., record_time: _Optional[_Union[datetime.datetime, _timestamp_pb2.Timestamp, _Mapping]] = ..., model_ref: _Optional[str] = ..., strategy: _Optional[_Union[QuestionStrategy, str]] = ..., seed: _Optional[int] = ..., next_orders: _Optional[int] = ..., correction: _Optional[_Union[Correction, _Mapping]] = ...) -> None: ...

class Correction(_message.Message):
    __slots__ = ("order", "proposed", "proposed_by")
    ORDER_FIELD_NUMBER: _ClassVar[int]
    PROPOSED_FIELD_NUMBER: _ClassVar[int]
    PROPOSED_BY_FIELD_NUMBER: _ClassVar[int]
    order: TaskOrder
    proposed: TaskOrder
    proposed_by: str
    def __init__(self, order: _Optional[_Union[TaskOrder, _Mapping]] = ..., proposed: _Optional[_Union[TaskOrder, _Mapping]] = ..., proposed_by: _Optional[str] = ...) -> None: ...

class SubmitPreferenceResponse(_message.Message):
    __slots__ = ("content_hash", "duplicate", "model", "next_question", "timings")
    CONTENT_HASH_FIELD_NUMBER: _ClassVar[int]
    DUPLICATE_FIELD_NUMBER: _ClassVar[int]
    MODEL_FIELD_NUMBER: _ClassVar[int]
    NEXT_QUESTION_FIELD_NUMBER: _ClassVar[int]
    TIMINGS_FIELD_NUMBER: _ClassVar[int]
    content_hash: str
    duplicate: bool
    model: Model
    next_question: Question
    timings: _containers.RepeatedCompositeFieldContainer[StageTiming]
    def __init__(self, content_hash: _Optional[str] = ..., duplicate: _Optional[bool] = ..., model: _Optional[_Union[Model, _Mapping]] = ..., next_question: _Optional[_Union[Question, _Mapping]] = ..., timings: _Optional[_Iterable[_Union[StageTiming, _Mapping]]] = ...) -> None: ...

class PlanMotionRequest(_message.Message):
    __slots__ = ("cell", "tool", "start", "goal", "options")
    CELL_FIELD_NUMBER: _ClassVar[int]
    TOOL_FIELD_NUMBER: _ClassVar[int]
    START_FIELD_NUMBER: _ClassVar[int]
    GOAL_FIELD_NUMBER: _ClassVar[int]
    OPTIONS_FIELD_NUMBER: _ClassVar[int]
    cell: CellSource
    tool: str
    start: _containers.RepeatedScalarFieldContainer[float]
    goal: _containers.RepeatedScalarFieldContainer[float]
    options: PlanningOptions
    def __init__(self, cell: _Optional[_Union[CellSource, _Mapping]] = ..., tool: _Optional[str] = ..., start: _Optional[_Iterable[float]] = ..., goal: _Optional[_Iterable[float]] = ..., options: _Optional[_Union[PlanningOptions, _Mapping]] = ...) -> None: ...

class PlanMotionResponse(_message.Message):
    __slots__ = ("result_code", "message", "planner", "trajectory", "timings")
    RESULT_CODE_FIELD_NUMBER: _ClassVar[int]
    MESSAGE_FIELD_NUMBER: _ClassVar[int]
    PLANNER_FIELD_NUMBER: _ClassVar[int]
    TRAJECTORY_FIELD_NUMBER: _ClassVar[int]
    TIMINGS_FIELD_NUMBER: _ClassVar[int]
    result_code: ResultCode
    message: str
    planner: str
    trajectory: JointTrajectory
    timings: _containers.RepeatedCompositeFieldContainer[StageTiming]
    def __init__(self, result_code: _Optional[_Union[ResultCode, str]] = ..., message: _Optional[str] = ..., planner: _Optional[str] = ..., trajectory: _Optional[_Union[JointTrajectory, _Mapping]] = ..., timings: _Optional[_Iterable[_Union[StageTiming, _Mapping]]] = ...) -> None: ...

class PlanCellRequest(_message.Message):
    __slots__ = ("cell", "part", "order", "model", "options", "world", "unknown_space", "view", "decoding", "allow_missing_features")
    CELL_FIELD_NUMBER: _ClassVar[int]
    PART_FIELD_NUMBER: _ClassVar[int]
    ORDER_FIELD_NUMBER: _ClassVar[int]
    MODEL_FIELD_NUMBER: _ClassVar[int]
    OPTIONS_FIELD_NUMBER: _ClassVar[int]
    WORLD_FIELD_NUMBER: _ClassVar[int]
    UNKNOWN_SPACE_FIELD_NUMBER: _ClassVar[int]
    VIEW_FIELD_NUMBER: _ClassVar[int]
    DECODING_FIELD_NUMBER: _ClassVar[int]
    ALLOW_MISSING_FEATURES_FIELD_NUMBER: _ClassVar[int]
    cell: CellSource
    part: PartSource
    order: str
    model: ModelSource
    options: PlanningOptions
    world: WorldModel
    unknown_space: UnknownSpacePolicy
    view: bool
    decoding: str
    allow_missing_features: bool
    def __init__(self, cell: _Optional[_Union[CellSource, _Mapping]] = ..., part: _Optional[_Union[PartSource, _Mapping]] = ..., order: _Optional[str] = ..., model: _Optional[_Union[ModelSource, _Mapping]] = ..., options: _Optional[_Union[PlanningOptions, _Mapping]] = ..., world: _Optional[_Union[WorldModel, str]] = ..., unknown_space: _Optional[_Union[UnknownSpacePolicy, str]] = ..., view: _Optional[bool] = ..., decoding: _Optional[str] = ..., allow_missing_features: _Optional[bool] = ...) -> None: ...

class Progress(_message.Message):
    __slots__ = ("stage", "message", "segment_index", "segment_count", "seconds", "step", "done", "total")
    STAGE_FIELD_NUMBER: _ClassVar[int]
    MESSAGE_FIELD_NUMBER: _ClassVar[int]
    SEGMENT_INDEX_FIELD_NUMBER: _ClassVar[int]
    SEGMENT_COUNT_FIELD_NUMBER: _ClassVar[int]
    SECONDS_FIELD_NUMBER: _ClassVar[int]
    STEP_FIELD_NUMBER: _ClassVar[int]
    DONE_FIELD_NUMBER: _ClassVar[int]
    TOTAL_FIELD_NUMBER: _ClassVar[int]
    stage: Stage
    message: str
    segment_index: int
    segment_count: int
    seconds: float
    step: str
    done: int
    total: int
    def __init__(self, stage: _Optional[_Union[Stage, str]] = ..., message: _Optional[str] = ..., segment_index: _Optional[int] = ..., segment_count: _Optional[int] = ..., seconds: _Optional[float] = ..., step: _Optional[str] = ..., done: _Optional[int] = ..., total: _Optional[int] = ...) -> None: ...

class CellPlan(_message.Message):
    __slots__ = ("result_code", "message", "cell", "part", "robot", "joint_names", "order", "segments", "cycle_time", "timings", "validation_json", "observation_json", "plan_json", "view_html")
    RESULT_CODE_FIELD_NUMBER: _ClassVar[int]
    MESSAGE_FIELD_NUMBER: _ClassVar[int]
    CELL_FIELD_NUMBER: _ClassVar[int]
    PART_FIELD_NUMBER: _ClassVar[int]
    ROBOT_FIELD_NUMBER: _ClassVar[int]
    JOINT_NAMES_FIELD_NUMBER: _ClassVar[int]
    ORDER_FIELD_NUMBER: _ClassVar[int]
    SEGMENTS_FIELD_NUMBER: _ClassVar[int]
    CYCLE_TIME_FIELD_NUMBER: _ClassVar[int]
    TIMINGS_FIELD_NUMBER: _ClassVar[int]
    VALIDATION_JSON_FIELD_NUMBER: _ClassVar[int]
    OBSERVATION_JSON_FIELD_NUMBER: _ClassVar[int]
    PLAN_JSON_FIELD_NUMBER: _ClassVar[int]
    VIEW_HTML_FIELD_NUMBER: _ClassVar[int]
    result_code: ResultCode
    message: str
    cell: str
    part: str
    robot: str
    joint_names: _containers.RepeatedScalarFieldContainer[str]
    order: _containers.RepeatedScalarFieldContainer[str]
    segments: _containers.RepeatedCompositeFieldContainer[Segment]
    cycle_time: float
    timings: _containers.RepeatedCompositeFieldContainer[StageTiming]
    validation_json: str
    observation_json: str
    plan_json: str
    view_html: str
    def __init__(self, result_code: _Optional[_Union[ResultCode, str]] = ..., message: _Optional[str] = ..., cell: _Optional[str] = ..., part: _Optional[str] = ..., robot: _Optional[str] = ..., joint_names: _Optional[_Iterable[str]] = ..., order: _Optional[_Iterable[str]] = ..., segments: _Optional[_Iterable[_Union[Segment, _Mapping]]] = ..., cycle_time: _Optional[float] = ..., timings: _Optional[_Iterable[_Union[StageTiming, _Mapping]]] = ..., validation_json: _Optional[str] = ..., observation_json: _Optional[str] = ..., plan_json: _Optional[str] = ..., view_html: _Optional[str] = ...) -> None: ...

class PlanCellResponse(_message.Message):
    __slots__ = ("progress", "plan")
    PROGRESS_FIELD_NUMBER: _ClassVar[int]
    PLAN_FIELD_NUMBER: _ClassVar[int]
    progress: Progress
    plan: CellPlan
    def __init__(self, progress: _Optional[_Union[Progress, _Mapping]] = ..., plan: _Optional[_Union[CellPlan, _Mapping]] = ...) -> None: ...

class StartPlanCellRequest(_message.Message):
    __slots__ = ("request", "request_id")
    REQUEST_FIELD_NUMBER: _ClassVar[int]
    REQUEST_ID_FIELD_NUMBER: _ClassVar[int]
    request: PlanCellRequest
    request_id: str
    def __init__(self, request: _Optional[_Union[PlanCellRequest, _Mapping]] = ..., request_id: _Optional[str] = ...) -> None: ...

class OperationMetadata(_message.Message):
    __slots__ = ("method", "state", "create_time", "update_time", "end_time", "progress", "cancel_requested")
    METHOD_FIELD_NUMBER: _ClassVar[int]
    STATE_FIELD_NUMBER: _ClassVar[int]
    CREATE_TIME_FIELD_NUMBER: _ClassVar[int]
    UPDATE_TIME_FIELD_NUMBER: _ClassVar[int]
    END_TIME_FIELD_NUMBER: _ClassVar[int]
    PROGRESS_FIELD_NUMBER: _ClassVar[int]
    CANCEL_REQUESTED_FIELD_NUMBER: _ClassVar[int]
    method: str
    state: OperationState
    create_time: _timestamp_pb2.Timestamp
    update_time: _timestamp_pb2.Timestamp
    end_time: _timestamp_pb2.Timestamp
    progress: Progress
    cancel_requested: bool
    def __init__(self, method: _Optional[str] = ..., state: _Optional[_Union[OperationState, str]] = ..., create_time: _Optional[_Union[datetime.datetime, _timestamp_pb2.Timestamp, _Mapping]] = ..., update_time: _Optional[_Union[datetime.datetime, _timestamp_pb2.Timestamp, _Mapping]] = ..., end_time: _Optional[_Union[datetime.datetime, _timestamp_pb2.Timestamp, _Mapping]] = ..., progress: _Optional[_Union[Progress, _Mapping]] = ..., cancel_requested: _Optional[bool] = ...) -> None: ...

class ValidateRequest(_message.Message):
    __slots__ = ("cell", "plan_json")
    CELL_FIELD_NUMBER: _ClassVar[int]
    PLAN_JSON_FIELD_NUMBER: _ClassVar[int]
    cell: CellSource
    plan_json: str
    def __init__(self, cell: _Optional[_Union[CellSource, _Mapping]] = ..., plan_json: _Optional[str] = ...) -> None: ...

class ValidateResponse(_message.Message):
    __slots__ = ("valid", "cycle_time", "report_json")
    VALID_FIELD_NUMBER: _ClassVar[int]
    CYCLE_TIME_FIELD_NUMBER: _ClassVar[int]
    REPORT_JSON_FIELD_NUMBER: _ClassVar[int]
    valid: bool
    cycle_time: float
    report_json: str
    def __init__(self, valid: _Optional[bool] = ..., cycle_time: _Optional[float] = ..., report_json: _Optional[str] = ...) -> None: ...
