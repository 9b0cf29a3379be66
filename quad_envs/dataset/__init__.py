"""The QuadTrack trajectory dataset: waypoint lists, their tags, loading, and complexity.

A trajectory is a list of 3D waypoints (metres, z up, no timing) that the drone must visit in
order. The dataset holds the reference report's 20 base shapes, exactly as it generates them,
plus derived variants; each has three tags: ``"common"`` (the 14 of the report's Table II) or
``"uncommon"``, its family (the base shape it comes from, or ``"composite"``), and its split
``"train"`` or ``"held_out"``::

    from quad_envs import trajectories
    trajectories.names("held_out")           # ['wheel', 'roll', ...]
    traj = trajectories.load("circle")       # or a path to your own CSV with header x,y,z
    traj.points, traj.tags, traj.length
    trajectories.complexity(traj.points, method="curvature")

Files: ``trajectories/<name>.csv`` (header ``x,y,z``, 3 decimals) and ``trajectories/index.json``,
installed as the package ``quad_envs.trajectory_data``. ``python -m quad_envs.dataset
regenerate`` rewrites them from :func:`generate`; ``... plots --out DIR`` draws them.
See docs/dataset.md.
"""

from __future__ import annotations

from quad_envs.dataset.records import COMMON_NAMES, BASE_NAMES, SPLITS, COMPLEXITY_METHODS, COORDINATE_BOUNDS, MAX_CSV_BYTES, MAX_WAYPOINTS, Trajectory, names, tags, load, read_csv, parse_csv, resolve_trajectories, mix_parts, looks_like_path, path_spec, split_pool, dataset_files
from quad_envs.dataset.procedural import PROCEDURAL, ProceduralConfig, procedural_path
from quad_envs.dataset.complexity import CURVATURE_SPACING_M, CURVATURE_SMOOTHING_M, CURVATURE_V_MAX, CURVATURE_A_LAT, CURVATURE_COLLINEAR_DEG, complexity, complexity_levels, curvature_profile
from quad_envs.dataset.generate import generate, format_csv, build_index, format_index, write_dataset
from quad_envs.dataset.plots import plot_gallery, plot_complexity
from quad_envs.dataset.cli import main, names_in

__all__ = ['COMMON_NAMES', 'BASE_NAMES', 'SPLITS', 'COMPLEXITY_METHODS', 'COORDINATE_BOUNDS', 'MAX_CSV_BYTES', 'MAX_WAYPOINTS', 'Trajectory', 'names', 'tags', 'load', 'read_csv', 'parse_csv', 'resolve_trajectories', 'mix_parts', 'looks_like_path', 'path_spec', 'split_pool', 'dataset_files', 'PROCEDURAL', 'ProceduralConfig', 'procedural_path', 'CURVATURE_SPACING_M', 'CURVATURE_SMOOTHING_M', 'CURVATURE_V_MAX', 'CURVATURE_A_LAT', 'CURVATURE_COLLINEAR_DEG', 'complexity', 'complexity_levels', 'curvature_profile', 'generate', 'format_csv', 'build_index', 'format_index', 'write_dataset', 'plot_gallery', 'plot_complexity', 'main', 'names_in']
