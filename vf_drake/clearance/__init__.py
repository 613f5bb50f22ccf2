"""Clearance between robot geometry and forbidden geometry, for the KeepClear fixture.

* :mod:`~vf_drake.clearance.query` — the per-tick signed distances and witness points;
* :mod:`~vf_drake.clearance.capsule_distance` — exact capsule-to-box/convex distances;
* :mod:`~vf_drake.clearance.shape_bounds` — bounding shapes for the broad phase;
* :mod:`~vf_drake.clearance.hollow_meshes`, :mod:`~vf_drake.clearance.moving_half_spaces` —
  forbidden geometry refused (a concave mesh, a half-space on a body);
* :mod:`~vf_drake.clearance.config` — the scenario's ``keep_clear:`` entries;
* :mod:`~vf_drake.clearance.visualizer` — the closest pairs in Meshcat.
"""
