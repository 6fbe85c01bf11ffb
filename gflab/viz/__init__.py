"""Pictures: grasp overlays (:mod:`gflab.viz.overlay`) and the panels of the notebook and reports
(:mod:`gflab.viz.panels`). Every picture is an H×W×3 uint8 RGB array; OpenCV is imported where it draws."""

from gflab.viz.overlay import (_overlap, draw_grasps, draw_label, draw_rectangle, draw_robot_base, heatmap,
                               outlined_text)
from gflab.viz.panels import (capture_panel, cloud_panel, depth_image, heatmap_panel, height_plot, overlay_image,
                              png_bytes, put_label, scatter_view, tile)

__all__ = ["_overlap", "capture_panel", "cloud_panel", "depth_image", "draw_grasps", "draw_label", "draw_rectangle",
           "draw_robot_base", "heatmap", "heatmap_panel", "height_plot", "outlined_text", "overlay_image",
           "png_bytes", "put_label", "scatter_view", "tile"]
