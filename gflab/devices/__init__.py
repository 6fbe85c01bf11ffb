"""Camera devices: RealSense capture and recordings (:mod:`gflab.devices.realsense`, needs the ``realsense`` extra)
(the lens-distortion undo applied to captures at load is :mod:`gflab.distortion`).

Nothing heavy is imported here.
"""
