"""Several glTF documents as one: every array concatenated, every index that points into one moved.

The first document's buffer stays at offset 0 and each other one follows it (4-byte aligned), so
every input bufferView is byte-identical in the result; the result's default scene holds the
first document's default-scene roots followed by each other document's. Index references are
those of the glTF 2.0 core schema plus texture references inside material extensions (any
``…Texture`` object's ``index``) and ``KHR_lights_punctual`` lights; other extensions' top-level
data is merged key by key (the first document's wins).
"""

import copy
from collections.abc import Callable
from typing import Any

from meshon.io.gltf import ALIGN, Document
from meshon.io.gltf_scene import scene_roots

ARRAYS = ("accessors", "animations", "bufferViews", "cameras", "images", "materials", "meshes", "nodes", "samplers",
          "skins", "textures")
LIGHTS = "KHR_lights_punctual"


def _texture_refs(value: Any, shift: Callable[[int], int]) -> None:
    """Move every ``{"index": k}`` under a key ending in ``Texture`` (core and extension texture infos)."""
    if isinstance(value, dict):
        for key, item in value.items():
            if key.endswith("Texture") and isinstance(item, dict) and "index" in item:
                item["index"] = shift(item["index"])
            _texture_refs(item, shift)
    elif isinstance(value, list):
        for item in value:
            _texture_refs(item, shift)


def _shifted(doc: dict, offsets: dict[str, int], view_offset: int) -> dict:
    """A copy of ``doc`` with every reference moved by ``offsets`` (per array) and bufferViews by ``view_offset`` bytes."""
    doc = copy.deepcopy(doc)
    o = offsets
    for node in doc.get("nodes", []):
        if "children" in node:
            node["children"] = [c + o["nodes"] for c in node["children"]]
        for key, array in (("mesh", "meshes"), ("skin", "skins"), ("camera", "cameras")):
            if key in node:
                node[key] += o[array]
        light = node.get("extensions", {}).get(LIGHTS)
        if isinstance(light, dict) and "light" in light:
            light["light"] += o["lights"]
    for mesh in doc.get("meshes", []):
        for primitive in mesh.get("primitives", []):
            primitive["attributes"] = {k: v + o["accessors"] for k, v in primitive["attributes"].items()}
            if "indices" in primitive:
                primitive["indices"] += o["accessors"]
            if "material" in primitive:
                primitive["material"] += o["materials"]
            if "targets" in primitive:
                primitive["targets"] = [{k: v + o["accessors"] for k, v in t.items()} for t in primitive["targets"]]
    for accessor in doc.get("accessors", []):
        if "bufferView" in accessor:
            accessor["bufferView"] += o["bufferViews"]
        sparse = accessor.get("sparse")
        if sparse:
            sparse["indices"]["bufferView"] += o["bufferViews"]
            sparse["values"]["bufferView"] += o["bufferViews"]
    for view in doc.get("bufferViews", []):
        view["buffer"] = 0
        view["byteOffset"] = view.get("byteOffset", 0) + view_offset
    for skin in doc.get("skins", []):
        skin["joints"] = [j + o["nodes"] for j in skin["joints"]]
        if "skeleton" in skin:
            skin["skeleton"] += o["nodes"]
        if "inverseBindMatrices" in skin:
            skin["inverseBindMatrices"] += o["accessors"]
    for animation in doc.get("animations", []):
        for channel in animation.get("channels", []):
            if "node" in channel.get("target", {}):
                channel["target"]["node"] += o["nodes"]
        for sampler in animation.get("samplers", []):
            sampler["input"] += o["accessors"]
            sampler["output"] += o["accessors"]
    _texture_refs(doc.get("materials", []), lambda k: k + o["textures"])
    for texture in doc.get("textures", []):
        if "source" in texture:
            texture["source"] += o["images"]
        if "sampler" in texture:
            texture["sampler"] += o["samplers"]
        for extension in texture.get("extensions", {}).values():  # KHR_texture_basisu, EXT_texture_webp, ...
            if isinstance(extension, dict) and "source" in extension:
                extension["source"] += o["images"]
    for image in doc.get("images", []):
        if "bufferView" in image:
            image["bufferView"] += o["bufferViews"]
    return doc


def merge(first: Document, others: list[Document]) -> tuple[Document, list[dict[str, int]]]:
    """One document with ``first`` and then each of ``others``; and where each other's arrays start in it."""
    result = Document(copy.deepcopy(first.json), bytearray(first.blob), first.path)
    out = result.json
    roots = scene_roots(first)
    node_offsets = []
    for doc in others:
        offsets = {k: len(out.get(k, [])) for k in ARRAYS}
        offsets["lights"] = len(out.get("extensions", {}).get(LIGHTS, {}).get("lights", []))
        result.blob.extend(b"\0" * (-len(result.blob) % ALIGN))
        shifted = _shifted(doc.json, offsets, len(result.blob))
        result.blob.extend(doc.blob)
        for key in ARRAYS:
            if shifted.get(key):
                out.setdefault(key, []).extend(shifted[key])
        for key in ("extensionsUsed", "extensionsRequired"):
            names = out.get(key, []) + [n for n in shifted.get(key, []) if n not in out.get(key, [])]
            if names:
                out[key] = names
        for name, extension in shifted.get("extensions", {}).items():
            mine = out.setdefault("extensions", {}).setdefault(name, {})
            if name == LIGHTS:
                mine.setdefault("lights", []).extend(extension.get("lights", []))
            elif isinstance(extension, dict) and isinstance(mine, dict):
                out["extensions"][name] = {**extension, **mine}
        roots += [r + offsets["nodes"] for r in scene_roots(doc)]
        node_offsets.append(offsets)
    scenes = out.setdefault("scenes", [{}])
    out.setdefault("scene", 0)
    scenes[out["scene"]] = {**scenes[out["scene"]], "nodes": roots}
    result._sync_buffer()
    return result, node_offsets
