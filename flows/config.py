"""The configuration as Hydra structured configs: each config group is checked against its dataclass.

Every group of ``conf/`` has a schema in Hydra's ConfigStore (``<group>/schema``, first in the
group's defaults list), generated from the frozen dataclass that its code reads (``Step1Config``,
``RegionConfig``, ...). Composition then fails at once, naming the key, on a typo
(``step1.iterationz=5``), a value of the wrong type (``step1.iterations=abc``) or a choice that
does not exist (``step3.barrier=ipcc``: "expected one of [ipc, paper]"). OmegaConf 2.3 knows no
``Literal``: each ``Literal`` field becomes an ``Enum`` of its choices in the schema, and
:func:`to_plain` turns them back into the strings the dataclasses expect.

Dependent values are interpolations: ``ipc_margin: ${mul:2.0,${.barrier_h}}`` follows
``barrier_h`` when it is swept (the ``mul`` resolver is registered here).

Call :func:`register_configs` before composing (the entry points and the test fixtures do).
"""

import dataclasses
import enum
import functools
import types
import typing
from dataclasses import field
from typing import Any

from hydra.core.config_store import ConfigStore
from omegaconf import MISSING, DictConfig, OmegaConf

from meshon.pipeline import import_path

# conf/<group> -> the dataclass that reads it (stage groups come from tasks/, see register_configs)
GROUPS: dict[str, tuple[str, tuple[str, ...]]] = {  # group -> ("module:Class", fields the YAML leaves out)
    "region": ("meshon.core.problem:RegionConfig", ()),
    "baseline": ("meshon.baselines.config:BaselineConfig", ("method",)),  # the benchmark sets the method
    "evaluation": ("evaluation.config:EvaluationConfig", ()),
    "vlm": ("meshon.vlm.config:VLMConfig", ()),
    "preview": ("meshon.render.config:RenderConfig", ()),
    "rig": ("meshon.rig.config:RigConfig", ()),
    "bvh": ("meshon.core.problem:BVHConfig", ()),
}


def _schema_type(annotation: Any, name: str) -> Any:
    """The OmegaConf-compatible type of a dataclass field annotation."""
    origin, args = typing.get_origin(annotation), typing.get_args(annotation)
    if origin is typing.Literal:
        return enum.Enum(name, {str(a): str(a) for a in args})  # type: ignore[misc]
    if origin in (typing.Union, types.UnionType) and type(None) in args:
        (inner,) = [a for a in args if a is not type(None)]
        return _schema_type(inner, name) | None
    if origin is tuple:
        return list[args[0]] if args else list[Any]
    if origin is dict:
        return dict[str, Any]
    if dataclasses.is_dataclass(annotation):
        return schema_of(annotation)
    return annotation


@functools.cache
def schema_of(cls: type, exclude: tuple[str, ...] = ()) -> type:
    """A dataclass with ``cls``'s fields (minus ``exclude``), in types OmegaConf checks, every value required."""
    hints = typing.get_type_hints(cls)
    fields = [(f.name, _schema_type(hints[f.name], f"{cls.__name__}.{f.name}"), field(default=MISSING))
              for f in dataclasses.fields(cls) if f.name not in exclude]
    return dataclasses.make_dataclass(f"{cls.__name__}Schema", fields)


def _multiply(a: Any, b: Any) -> float:
    return float(a) * float(b)


@functools.cache
def register_configs() -> None:
    """Store every group's schema in Hydra's ConfigStore and register the ``mul`` resolver."""
    from tasks import stage_tasks

    OmegaConf.register_new_resolver("mul", _multiply, replace=True)
    store = ConfigStore.instance()
    groups = {**GROUPS, **{t.section: (t.spec.config, ()) for t in stage_tasks().values()}}
    for group, (path, exclude) in groups.items():
        store.store(group=group, name="schema", node=schema_of(import_path(path), exclude))


def to_plain(cfg: DictConfig) -> dict[str, Any]:
    """A composed config as plain, resolved containers (enums as their strings), for tasks and cache keys."""
    plain = OmegaConf.to_container(cfg, resolve=True, enum_to_str=True)
    assert isinstance(plain, dict)
    return typing.cast(dict[str, Any], plain)
