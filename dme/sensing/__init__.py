"""Simulated sensing: a depth camera that sees labelled meshes the way a real single view does."""

from dme.sensing.depth_camera import DepthCameraConfig, DepthView, LabelledMesh, SensorPose, render_depth_view

__all__ = ["DepthCameraConfig", "DepthView", "LabelledMesh", "SensorPose", "render_depth_view"]
