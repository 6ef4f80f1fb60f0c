"""Cameras (synthetic, OpenCV, replay), the camera model, rendering and detection."""

from microdex.vision.camera_clock import CameraClock
from microdex.vision.camera_model import CameraModel, homogeneous_apply
from microdex.vision.frame import Camera, Frame, to_grey_uint8
from microdex.vision.objects import ObjectDetection, detect_object_pose
from microdex.vision.opencv_camera import OpenCVCamera
from microdex.vision.render import (
    Optics,
    StationView,
    render,
    render_geometry,
    view_of_scene,
)
from microdex.vision.replay import ReplayCamera, read_image
from microdex.vision.synthetic import SyntheticCamera
from microdex.vision.tips import detect_tips, fit_disc, noise_level, refine_tip

__all__ = [
    "Camera",
    "CameraClock",
    "CameraModel",
    "Frame",
    "ObjectDetection",
    "OpenCVCamera",
    "Optics",
    "ReplayCamera",
    "StationView",
    "SyntheticCamera",
    "detect_object_pose",
    "detect_tips",
    "fit_disc",
    "homogeneous_apply",
    "noise_level",
    "read_image",
    "refine_tip",
    "render",
    "render_geometry",
    "to_grey_uint8",
    "view_of_scene",
]
