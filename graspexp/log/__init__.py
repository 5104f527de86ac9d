"""One MCAP file per run (`runs/OBJECT/trials.mcap`): channels, schemas, a crash-safe writer and a
tolerant reader.

* MCAP profile ``graspexp``; every channel is JSON-encoded (``message_encoding = "json"``) with a
  JSON schema (``schema encoding = "jsonschema"``; schema.py).
* Metadata record ``graspexp.run``: the run header (object, mode, seed, workers, config,
  graspexp_version, created, format); each value is stored as JSON text. Each resume adds a
  ``graspexp.resume`` metadata record with the resuming session's header.
* Channels (topic: schema):

  ``/graspexp/trial``: ``graspexp.Trial``, one record per finished trial (see TRIAL_SCHEMA)
  ``/graspexp/state``: ``graspexp.State``, each FSM transition
  ``/graspexp/joints``: ``graspexp.JointState``, arm joint positions (rad) along the motion
  ``/graspexp/ft``: ``graspexp.Wrench``, force (N) / torque (N m) at the F/T sensor
  ``/graspexp/gripper``: ``graspexp.Gripper``, finger gap (m)
  ``/graspexp/plan``: ``graspexp.Plan``, the planner's result
  ``/tf``: ``foxglove.FrameTransforms``, robot links, object (true, estimated), grasp
  ``/graspexp/pose/NAME``: ``foxglove.PoseInFrame``, e.g. object_true, object_estimated, grasp
  ``/camera/NAME/image``: ``foxglove.CompressedImage`` (PNG)
  ``/graspexp/log``: ``foxglove.Log``, free text

  Foxglove messages carry quaternions as {x, y, z, w}; graspexp's own records and everything
  in Python use (w, x, y, z) (encoding.py converts).

A trial's messages (trial_log.py) are written together, ending with its ``/graspexp/trial``
record, and flushed to the OS at the trial's end (writer.py: also the run clock, fsync and
resume). A killed writer loses at most the trial in flight: the reader (reader.py) stops at the
first damaged byte and counts only complete trial records. compare.py compares two logs' trials.
"""

from graspexp.log.encoding import foxglove_pose, foxglove_time, pose_from_foxglove, to_json_value
from graspexp.log.reader import (
    LogMessage,
    LogScan,
    TrialSlice,
    read_header,
    read_messages,
    read_trial_slice,
    read_trials,
    scan,
)
from graspexp.log.schema import (
    FORMAT,
    FT_TOPIC,
    GRIPPER_TOPIC,
    IMAGE_TOPIC_FMT,
    JOINTS_TOPIC,
    MAGIC,
    PLAN_TOPIC,
    POSE_TOPIC_PREFIX,
    PROFILE,
    RESUME_METADATA,
    RUN_METADATA,
    SCHEMAS,
    STATE_TOPIC,
    TEXT_TOPIC,
    TF_TOPIC,
    TOPIC_SCHEMAS,
    TRIAL_GAP_NS,
    TRIAL_SCHEMA,
    TRIAL_TOPIC,
    schema_for_topic,
)
from graspexp.log.trial_log import TrialLog
from graspexp.log.writer import RunLog

__all__ = [
    "FORMAT",
    "FT_TOPIC",
    "GRIPPER_TOPIC",
    "IMAGE_TOPIC_FMT",
    "JOINTS_TOPIC",
    "MAGIC",
    "PLAN_TOPIC",
    "POSE_TOPIC_PREFIX",
    "PROFILE",
    "RESUME_METADATA",
    "RUN_METADATA",
    "SCHEMAS",
    "STATE_TOPIC",
    "TEXT_TOPIC",
    "TF_TOPIC",
    "TOPIC_SCHEMAS",
    "TRIAL_GAP_NS",
    "TRIAL_SCHEMA",
    "TRIAL_TOPIC",
    "LogMessage",
    "LogScan",
    "RunLog",
    "TrialLog",
    "TrialSlice",
    "foxglove_pose",
    "foxglove_time",
    "pose_from_foxglove",
    "read_header",
    "read_messages",
    "read_trial_slice",
    "read_trials",
    "scan",
    "schema_for_topic",
    "to_json_value",
]
