"""Prefect task: Step 4, elastic deformation through per-face Jacobians (``conf/step4``, :mod:`meshon.deform.elastic`)."""

from meshon.pipeline import StageSpec
from tasks.stage import stage_task

SECTION = "step4"
SPEC = StageSpec("step4_elastic", "meshon.deform.elastic:elastic_deform", "meshon.deform.config:Step4Config")
TASK = stage_task(SPEC)
