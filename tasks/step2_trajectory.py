"""Prefect task: Step 2, trajectory-based intersection solve R2 (``conf/step2``, :mod:`meshon.rigid.trajectory`).

It also solves towards Step 1's other minima when it follows Step 1.
"""

from meshon.pipeline import StageSpec
from tasks.stage import stage_task

SECTION = "step2"
SPEC = StageSpec("step2_trajectory", "meshon.rigid.trajectory:trajectory_solve", "meshon.rigid.configs:Step2Config",
                 follows="step1_tight_fit")
TASK = stage_task(SPEC)
