"""The workspace: barrier functions, scenes, occupancy maps and the built-in scene files.

- :mod:`cbf_ompl.geometry.barriers`: the barrier shapes (one module each) and
  :class:`~cbf_ompl.geometry.barriers.BarrierSet`, which answers the safety
  gate's questions;
- :mod:`cbf_ompl.geometry.scene`: the scene model (bounds, obstacles, start,
  goal) and its free-space queries; :mod:`~cbf_ompl.geometry.scene_file`
  reads and writes scene files, :mod:`~cbf_ompl.geometry.builtin_scenes`
  finds the scenes shipped in ``geometry/scenes/``;
- :mod:`~cbf_ompl.geometry.gridmap`, :mod:`~cbf_ompl.geometry.mapfile`,
  :mod:`~cbf_ompl.geometry.gridcover`, :mod:`~cbf_ompl.geometry.mapscene`:
  occupancy-grid maps, their files, their cover by circle barriers, and what
  a map adds to a scene.

No OMPL objects here: everything works on numpy arrays and plain floats.
"""
