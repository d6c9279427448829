"""Library results to protobuf messages."""

from __future__ import annotations

import numpy as np
from google.protobuf.duration_pb2 import Duration

from robots.motion import MotionStatus
from robots.trajectory import Trajectory
from service.grpc.gen import planner_pb2 as pb
from service.planning.cellplan import PlannedSegment

MOTION_CODES = {
    MotionStatus.SUCCESS: pb.RESULT_CODE_SUCCESS,
    MotionStatus.START_IN_COLLISION: pb.RESULT_CODE_START_STATE_IN_COLLISION,
    MotionStatus.GOAL_IN_COLLISION: pb.RESULT_CODE_GOAL_IN_COLLISION,
    MotionStatus.START_OUT_OF_BOUNDS: pb.RESULT_CODE_START_STATE_INVALID,
    MotionStatus.GOAL_OUT_OF_BOUNDS: pb.RESULT_CODE_GOAL_STATE_INVALID,
    MotionStatus.NO_SOLUTION: pb.RESULT_CODE_PLANNING_FAILED,
}

SEGMENT_KINDS = {
    "transit": pb.SEGMENT_KIND_TRANSIT,
    "approach": pb.SEGMENT_KIND_APPROACH,
    "retreat": pb.SEGMENT_KIND_RETREAT,
    "tool_change": pb.SEGMENT_KIND_TOOL_CHANGE,
    "view": pb.SEGMENT_KIND_VIEW,
}


def trajectory(joint_names: list[str], traj: Trajectory) -> pb.JointTrajectory:
    """Every stored sample; time_from_start counts from the trajectory's own start."""
    out = pb.JointTrajectory(joint_names=joint_names)
    t0 = float(traj.t[0])
    for t, q, qd, qdd in zip(traj.t, traj.q, traj.qd, traj.qdd, strict=True):
        stamp = Duration()
        stamp.FromNanoseconds(round((float(t) - t0) * 1e9))
        out.points.add(
            positions=q.tolist(),
            velocities=qd.tolist(),
            accelerations=qdd.tolist(),
            time_from_start=stamp,
        )
    return out


def segment(joint_names: list[str], planned: PlannedSegment) -> pb.Segment:
    seg = planned.segment
    return pb.Segment(
        kind=SEGMENT_KINDS[seg.kind],
        start=seg.start,
        end=seg.end,
        tool=seg.tool,
        planner=planned.planner,
        trajectory=trajectory(joint_names, seg.trajectory),
        planning_seconds=planned.planning_time,
        timing_seconds=planned.timing_time,
    )


def timings(**stages: float) -> list[pb.StageTiming]:
    return [pb.StageTiming(stage=k, seconds=float(v)) for k, v in stages.items()]


def as_array(values) -> np.ndarray:
    return np.asarray(list(values), dtype=float)
