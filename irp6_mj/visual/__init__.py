"""Pictures of runs: OpenGL set-up (:mod:`~irp6_mj.visual.gl`), the camera
(:mod:`~irp6_mj.visual.camera`), the text overlay (:mod:`~irp6_mj.visual.overlay`), the
frame renderer with its ghost of q_d (:mod:`~irp6_mj.visual.renderer`), frames of a
stepped simulation (:mod:`~irp6_mj.visual.recording`), mp4 encoding
(:mod:`~irp6_mj.visual.mp4`), videos of runs (:mod:`~irp6_mj.visual.video`), the paper's
figures (:mod:`~irp6_mj.visual.plots`) and MuJoCo's interactive viewer
(:mod:`~irp6_mj.visual.viewer`).
"""
