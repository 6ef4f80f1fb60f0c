"""Frozen data of a manipulation: object, fingers, contacts, substrate, stages, task, pose."""

from microdex.model.body import Body
from microdex.model.camera import CameraSettings
from microdex.model.parts import (
    FACE_MODELS,
    FIBRE_LAWS,
    FINGER_COUNT,
    RELEASE_STRATEGIES,
    ContactParams,
    DesignRange,
    Finger,
    ModelOptions,
    StageLimits,
    StationLayout,
    Substrate,
    Task,
)
from microdex.model.pose import Pose
from microdex.model.scene import Scene

__all__ = [
    "FACE_MODELS",
    "FIBRE_LAWS",
    "FINGER_COUNT",
    "RELEASE_STRATEGIES",
    "Body",
    "CameraSettings",
    "ContactParams",
    "DesignRange",
    "Finger",
    "ModelOptions",
    "Pose",
    "Scene",
    "StageLimits",
    "StationLayout",
    "Substrate",
    "Task",
]
