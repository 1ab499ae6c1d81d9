"""Prefect task: Step 1, rigid tight fit R1 (``conf/step1``, :mod:`meshon.rigid.tight_fit`)."""

from meshon.pipeline import StageSpec
from tasks.stage import stage_task

SECTION = "step1"
SPEC = StageSpec("step1_tight_fit", "meshon.rigid.tight_fit:tight_fit", "meshon.rigid.configs:Step1Config")
TASK = stage_task(SPEC)
