"""Synthetic grasp data: procedural/pybullet_data objects, stable tabletop scenes, ray-cast or SAPIEN
renders, geometric antipodal labels, Jacquard-format datasets and RGB-D capture folders.

Modules (import them directly; this package imports nothing heavy):

- :mod:`gflab.data.synth.objects` — the object catalogue (``rnd-NNN`` = pybullet_data ``random_urdfs``,
  ``proc-NNN`` = seeded procedural shapes), the fixed object-wise split, mesh loading, stable poses.
- :mod:`gflab.data.synth.scene` — tabletop scenes (single object / clutter), appearance, cameras.
- :mod:`gflab.data.synth.render` — Open3D ``RaycastingScene`` renderer, SAPIEN camera renderer,
  stereo-like depth noise.
- :mod:`gflab.data.synth.labels` — antipodal parallel-jaw grasp analysis and projection to ``Grasp2D``.
- :mod:`gflab.data.synth.generate` — ``generate_dataset`` (Jacquard layout, resumable, multiprocess).
- :mod:`gflab.data.synth.captures` — ``make_capture_scene`` (gflab capture folders with ground truth).
"""
