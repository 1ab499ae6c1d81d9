"""A glTF 2.0 document as its JSON and one binary buffer, edited in place so that nothing else changes.

MeshOn writes glTF by editing the input document rather than re-exporting it: new data (fitted
positions, normals, skin weights) is appended after the existing bytes as new accessors, and only
the JSON entries that point at it change, so every node, material, texture, UV, skin, animation
and extension of the input is in the output and every bufferView it had is byte-identical.

A document holds all of its buffers as one: external ``.bin`` files and ``data:`` URIs are read
and concatenated (each bufferView's ``byteOffset`` moved accordingly), and images given by URI are
moved into the buffer, so a document always writes as one self-contained GLB or ``.gltf``.
"""

import base64
import copy
import json
import mimetypes
import struct
import urllib.parse
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from meshon.core.errors import InputError

GLB_MAGIC, GLB_VERSION = b"glTF", 2
CHUNK_JSON, CHUNK_BIN = 0x4E4F534A, 0x004E4942
FLOAT, UNSIGNED_SHORT = 5126, 5123  # componentType codes
COMPONENT: dict[int, type[np.number]] = {5120: np.int8, 5121: np.uint8, 5122: np.int16, 5123: np.uint16, 5125: np.uint32, 5126: np.float32}
WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}
UNSUPPORTED = {"KHR_draco_mesh_compression": "Draco-compressed", "EXT_meshopt_compression": "meshopt-compressed"}
ALIGN = 4  # bytes; every component type is at most 4 bytes wide


def _pad(data: bytes, fill: bytes = b"\0") -> bytes:
    return data + fill * (-len(data) % ALIGN)


@dataclass
class Document:
    """A glTF document: ``json`` (the parsed JSON) and ``blob`` (buffer 0, holding every buffer's bytes)."""

    json: dict
    blob: bytearray = field(default_factory=bytearray)
    path: Path | None = None

    def items(self, key: str) -> list[dict]:
        """The top-level array ``key`` (``nodes``, ``meshes``, …), created empty if absent."""
        return self.json.setdefault(key, [])

    # --- reading ------------------------------------------------------------------------------------
    def read_accessor(self, index: int) -> np.ndarray:
        """Accessor ``index`` as a (count, width) float64 array (normalized integers mapped to [0, 1] / [-1, 1])."""
        accessor = self.json["accessors"][index]
        dtype = np.dtype(COMPONENT[accessor["componentType"]]).newbyteorder("<")
        width, count = WIDTH[accessor["type"]], accessor["count"]
        values = np.zeros((count, width), dtype=np.float64)
        if "bufferView" in accessor:
            values = self._view_array(accessor["bufferView"], accessor.get("byteOffset", 0), dtype, width, count)
        if "sparse" in accessor:
            sparse = accessor["sparse"]
            idx = sparse["indices"]
            ids = self._view_array(idx["bufferView"], idx.get("byteOffset", 0),
                                   np.dtype(COMPONENT[idx["componentType"]]).newbyteorder("<"), 1, sparse["count"])
            val = sparse["values"]
            values = values.copy()
            values[ids[:, 0].astype(np.int64)] = self._view_array(val["bufferView"], val.get("byteOffset", 0), dtype,
                                                                  width, sparse["count"])
        if accessor.get("normalized"):
            largest = float(np.iinfo(dtype).max)
            values = np.maximum(values / largest, -1.0)
        return values

    def _view_array(self, view_index: int, offset: int, dtype: np.dtype, width: int, count: int) -> np.ndarray:
        view = self.json["bufferViews"][view_index]
        start = view.get("byteOffset", 0) + offset
        stride = view.get("byteStride") or dtype.itemsize * width
        if count == 0:
            return np.zeros((0, width))
        end = start + stride * (count - 1) + dtype.itemsize * width
        if end > len(self.blob):
            raise InputError(f"{self.path}: bufferView {view_index} reaches byte {end}, past its buffer's end")
        rows = np.ndarray((count, width), dtype=dtype, buffer=self.blob, offset=start, strides=(stride, dtype.itemsize))
        return rows.astype(np.float64)

    def view_bytes(self, view_index: int) -> bytes:
        """The bytes of bufferView ``view_index``."""
        view = self.json["bufferViews"][view_index]
        start = view.get("byteOffset", 0)
        return bytes(self.blob[start:start + view["byteLength"]])

    # --- appending ----------------------------------------------------------------------------------
    def append_view(self, data: bytes, target: int | None = None) -> int:
        """Append ``data`` to the buffer as a new bufferView (4-byte aligned); its index."""
        self.blob.extend(b"\0" * (-len(self.blob) % ALIGN))
        view: dict[str, Any] = {"buffer": 0, "byteOffset": len(self.blob), "byteLength": len(data)}
        if target is not None:
            view["target"] = target
        self.blob.extend(data)
        self._sync_buffer()
        self.items("bufferViews").append(view)
        return len(self.json["bufferViews"]) - 1

    def append_accessor(self, values: np.ndarray, component: int = FLOAT, kind: str | None = None,
                        normalized: bool = False, target: int | None = 34962) -> int:
        """Append ``values`` (count, width) as a new accessor of ``component`` type; its index (min/max for floats)."""
        values = np.asarray(values)
        values = values.reshape(len(values), -1)
        width = values.shape[1]
        kind = kind or {1: "SCALAR", 2: "VEC2", 3: "VEC3", 4: "VEC4", 16: "MAT4"}[width]
        data = np.ascontiguousarray(values, dtype=np.dtype(COMPONENT[component]).newbyteorder("<"))
        accessor: dict[str, Any] = {"bufferView": self.append_view(data.tobytes(), target), "componentType": component,
                                    "count": len(values), "type": kind}
        if normalized:
            accessor["normalized"] = True
        if component == FLOAT and len(values) and kind != "MAT4":
            accessor["min"] = [float(x) for x in data.min(axis=0)]
            accessor["max"] = [float(x) for x in data.max(axis=0)]
        self.items("accessors").append(accessor)
        return len(self.json["accessors"]) - 1

    def _sync_buffer(self) -> None:
        buffers = self.items("buffers")
        if not buffers:
            buffers.append({})
        buffers[0]["byteLength"] = len(self.blob)
        buffers[0].pop("uri", None)

    # --- writing ------------------------------------------------------------------------------------
    def glb_bytes(self) -> bytes:
        """The document as a GLB (JSON chunk + BIN chunk)."""
        doc = copy.deepcopy(self.json)
        if self.blob:
            doc.setdefault("buffers", [{}])[0] = {**doc["buffers"][0], "byteLength": len(self.blob)}
            doc["buffers"][0].pop("uri", None)
        text = _pad(json.dumps(doc, separators=(",", ":")).encode("utf-8"), b" ")
        chunks = struct.pack("<II", len(text), CHUNK_JSON) + text
        if self.blob:
            binary = _pad(bytes(self.blob))
            chunks += struct.pack("<II", len(binary), CHUNK_BIN) + binary
        return struct.pack("<4sII", GLB_MAGIC, GLB_VERSION, 12 + len(chunks)) + chunks

    def gltf_text(self) -> str:
        """The document as one self-contained ``.gltf`` (the buffer as a base64 ``data:`` URI)."""
        doc = copy.deepcopy(self.json)
        if self.blob:
            encoded = base64.b64encode(bytes(self.blob)).decode("ascii")
            doc["buffers"][0] = {**doc["buffers"][0], "byteLength": len(self.blob),
                                 "uri": f"data:application/octet-stream;base64,{encoded}"}
        return json.dumps(doc, indent=1)

    def write(self, dst: str | Path) -> Path:
        """Write to ``dst`` as GLB or self-contained ``.gltf`` by its suffix, atomically."""
        from meshon.io.atomic import atomic_write

        dst = Path(dst)
        if dst.suffix.lower() == ".gltf":
            text = self.gltf_text()
            return atomic_write(dst, lambda p: p.write_text(text, encoding="utf-8"))
        data = self.glb_bytes()
        return atomic_write(dst, lambda p: p.write_bytes(data))


def _uri_bytes(uri: str, folder: Path, where: str) -> bytes:
    if uri.startswith("data:"):
        header, _, payload = uri.partition(",")
        return base64.b64decode(payload) if header.endswith(";base64") else urllib.parse.unquote_to_bytes(payload)
    file = folder / urllib.parse.unquote(uri)
    if not file.is_file():
        raise InputError(f"{where}: refers to {uri!r}, which is missing ({file})")
    return file.read_bytes()


def read_document(path: str | Path) -> Document:
    """Read a ``.glb`` or ``.gltf`` (with its external or embedded buffers and images) as one :class:`Document`."""
    path = Path(path)
    return parse_document(path.read_bytes(), path)


def parse_document(data: bytes, path: Path) -> Document:
    """A :class:`Document` from GLB or glTF ``data``; ``path`` names it in errors and resolves relative URIs."""
    chunks: list[bytes] = []
    try:
        if data[:4] == GLB_MAGIC:
            _, version, _ = struct.unpack_from("<4sII", data, 0)
            if version != GLB_VERSION:
                raise InputError(f"{path}: GLB version {version}; only glTF 2.0 is supported")
            offset = 12
            doc: dict = {}
            while offset + 8 <= len(data):
                length, kind = struct.unpack_from("<II", data, offset)
                body = data[offset + 8:offset + 8 + length]
                if kind == CHUNK_JSON:
                    doc = json.loads(body)
                elif kind == CHUNK_BIN:
                    chunks.append(body)
                offset += 8 + length
        else:
            doc = json.loads(data)
    except (ValueError, struct.error) as exc:
        raise InputError(f"{path}: not a valid glTF/GLB file ({exc})") from exc
    if not isinstance(doc, dict) or not str(doc.get("asset", {}).get("version", "")).startswith("2"):
        raise InputError(f"{path}: not a glTF 2.0 document (asset.version is missing or not 2.x)")
    for name, what in UNSUPPORTED.items():
        if name in doc.get("extensionsRequired", []):
            raise InputError(f"{path}: its meshes are {what} ({name}); decompress it first, e.g. "
                             f"`npx @gltf-transform/cli copy {path.name} plain.glb`")
    blob = bytearray()
    starts = []
    for k, buffer in enumerate(doc.get("buffers", [])):
        if "uri" in buffer:
            content = _uri_bytes(buffer["uri"], path.parent, str(path))
        elif k == 0 and chunks:
            content = chunks[0]
        else:
            raise InputError(f"{path}: buffer {k} has no uri and there is no GLB binary chunk for it")
        blob.extend(b"\0" * (-len(blob) % ALIGN))
        starts.append(len(blob))
        blob.extend(content[:buffer.get("byteLength", len(content))])
    for view in doc.get("bufferViews", []):
        view["byteOffset"] = view.get("byteOffset", 0) + starts[view["buffer"]]
        view["buffer"] = 0
    document = Document(doc, blob, path)
    if doc.get("buffers"):
        doc["buffers"] = [{k: v for k, v in doc["buffers"][0].items() if k != "uri"}]
        document._sync_buffer()
    for image in doc.get("images", []):  # an image by URI moves into the buffer: the output is one file
        if "uri" in image:
            uri = image.pop("uri")
            image["bufferView"] = document.append_view(_uri_bytes(uri, path.parent, str(path)))
            guessed = uri.split(";")[0][5:] if uri.startswith("data:") else mimetypes.guess_type(uri)[0]
            image.setdefault("mimeType", guessed or "image/png")
    return document
