"""``contactbench reproduce ipcc``: thesis Table 3.2 / Fig. 3.4 (the sphere sweep).

- :mod:`.cases`: the scene, the start grid and its convention, the thesis' figures;
- :mod:`.sweep`: one isolated, resumable row per (oracle, start), and the summary;
- :mod:`.plot`: the polar success plot.
"""

from contactbench.reproduce.ipcc.cases import (
    ANGLE_STEP_DEG,
    DISTANCES_M,
    THESIS_TABLE_3_2,
    GraspScene,
    sphere_scene,
    sphere_start,
    sweep_grid,
)
from contactbench.reproduce.ipcc.sweep import (
    ERROR,
    ORACLES,
    resume_rows,
    run_start,
    run_sweep,
    settings,
    summarise,
)
from contactbench.reproduce.ipcc.tables import table_3_2

__all__ = ["ANGLE_STEP_DEG", "DISTANCES_M", "ERROR", "ORACLES", "THESIS_TABLE_3_2",
           "GraspScene", "resume_rows", "run_start", "run_sweep", "settings", "sphere_scene",
           "sphere_start", "summarise", "sweep_grid", "table_3_2"]
