"""Prefect task: initialization R0 (``conf/init``, :mod:`meshon.rigid.initialize`)."""

from meshon.pipeline import StageSpec
from tasks.stage import stage_task

SECTION = "init"
SPEC = StageSpec("initialize", "meshon.rigid.initialize:initialize", "meshon.rigid.configs:InitConfig")
TASK = stage_task(SPEC)
