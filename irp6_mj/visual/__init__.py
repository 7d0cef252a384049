"""Pictures of runs: OpenGL set-up (:mod:`~irp6_mj.visual.gl`), the arm's joints and ranges
read from its model (:mod:`~irp6_mj.visual.joints`), the camera fitted to the links' swept
volume (:mod:`~irp6_mj.visual.camera`; the spheres that cover the links:
:mod:`~irp6_mj.visual.spheres`), the overlay with its per-joint gauges
(:mod:`~irp6_mj.visual.overlay`, :mod:`~irp6_mj.visual.gauges`), the frame renderer with
its ghost of q_d (:mod:`~irp6_mj.visual.renderer`; the ghost's and the red tint's look:
:mod:`~irp6_mj.visual.ghost`), frames of a stepped simulation
(:mod:`~irp6_mj.visual.recording`), mp4 encoding (:mod:`~irp6_mj.visual.mp4`), videos of
runs (:mod:`~irp6_mj.visual.video`; their frames: :mod:`~irp6_mj.visual.clip`), the
paper's figures (:mod:`~irp6_mj.visual.plots`) and MuJoCo's interactive viewer with the
same ghost, tint and overlay (:mod:`~irp6_mj.visual.viewer`,
:mod:`~irp6_mj.visual.viewer_scene`, its window :mod:`~irp6_mj.visual.viewer_window`).
"""
