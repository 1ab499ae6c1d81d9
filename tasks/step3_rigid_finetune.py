"""Prefect task: Step 3, rigid finetuning with the IPC barrier R3 (``conf/step3``, :mod:`meshon.rigid.finetune`).

It also runs from Step 2's other free poses when it follows Step 2.
"""

from meshon.pipeline import StageSpec
from tasks.stage import stage_task

SECTION = "step3"
SPEC = StageSpec("step3_rigid_finetune", "meshon.rigid.finetune:rigid_finetune", "meshon.rigid.configs:Step3Config",
                 follows="step2_trajectory")
TASK = stage_task(SPEC)
