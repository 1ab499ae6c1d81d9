"""Prefect task: Step 1, rigid tight fit R1 (``conf/step1``, :mod:`meshon.rigid.tight_fit`).

It also fits Init's other candidates when it follows Init."""

from meshon.pipeline import StageSpec
from tasks.stage import stage_task

SECTION = "step1"
SPEC = StageSpec("step1_tight_fit", "meshon.rigid.tight_fit:tight_fit", "meshon.rigid.configs:Step1Config",
                 follows="initialize")
TASK = stage_task(SPEC)
