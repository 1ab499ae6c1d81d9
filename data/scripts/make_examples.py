"""Build data/examples/ reproducibly: copy the real meshes and derive each region file.

    python data/scripts/make_examples.py [--source ../shared/data/meshes]

Region rules (faces are kept when their centroid satisfies the rule):
  near_accessory  within `radius` x accessory bbox diagonal of the accessory as placed in its file
                  (the MakeHuman and Hubs assets share the base's frame, so this is where an artist put them)
  finger_band     on the finger with the farthest tip from the wrist boundary, at geodesic distance
                  [lo, hi] from that tip (base units): where a ring sits
  limb_band       at geodesic distance [lo, hi] from the mesh's open cut (base units): a band round the limb
  slab            |centroid . axis - offset| < half_width (procedural examples)
"""

import argparse
import shutil
from pathlib import Path

import numpy as np
import scipy.sparse as sp
import trimesh
import yaml

from meshon.geometry.bvh import TriangleBVH
from meshon.io.mesh import load_mesh

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT / "data"

EXAMPLES = {
    "hat_head_makehuman": {
        "base": ("base_head_makehuman.obj", "a head of a man"),
        "accessory": ("acc_hat_fedora_makehuman.obj", "a fedora hat", "stiff felt"),
        "region": {"rule": "near_accessory", "radius": 0.06},
    },
    "glasses_head_hubs": {
        "base": ("base_head_hubs.obj", "a stylised bald head"),
        "accessory": ("acc_glasses_aviators_hubs.obj", "aviator glasses", "metal"),
        "region": {"rule": "near_accessory", "radius": 0.05},
    },
    "ring_hand_makehuman": {
        "base": ("base_hand_makehuman_right.obj", "a right hand"),
        "accessory": ("acc_ring_band_massey.obj", "a plain ring", "gold"),
        "region": {"rule": "finger_band", "lo": 0.55, "hi": 0.68},
    },
    "band_arm_makehuman": {
        "base": ("base_arm_makehuman_left.obj", "a left arm"),
        "accessory": ("acc_ring_band_massey.obj", "a wide bracelet band", "leather"),
        "region": {"rule": "limb_band", "lo": 2.6, "hi": 3.1},
    },
}


def _geodesic_from(mesh: trimesh.Trimesh, sources: np.ndarray) -> np.ndarray:
    edges = mesh.edges_unique
    graph = sp.coo_matrix((mesh.edges_unique_length, (edges[:, 0], edges[:, 1])), shape=(len(mesh.vertices),) * 2)
    return sp.csgraph.dijkstra(graph, directed=False, indices=sources, min_only=True)


def _boundary_vertices(faces: np.ndarray) -> np.ndarray:
    edges = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    unique, counts = np.unique(edges, axis=0, return_counts=True)
    return np.unique(unique[counts == 1])


def region_faces(base_path: Path, acc_path: Path, rule: dict) -> np.ndarray:
    base = load_mesh(base_path)
    centroids = base.vertices[base.faces].mean(axis=1)
    kind = rule["rule"]
    if kind == "near_accessory":
        acc = load_mesh(acc_path)
        distance = TriangleBVH(acc.vertices, acc.faces).distance(centroids)
        return np.flatnonzero(distance < rule["radius"] * acc.bbox_diagonal)
    mesh = trimesh.Trimesh(base.vertices, base.faces, process=False)
    from_cut = _geodesic_from(mesh, _boundary_vertices(base.faces))
    if kind == "limb_band":
        per_face = from_cut[base.faces].mean(axis=1)
    elif kind == "finger_band":
        tip = int(np.argmax(from_cut))
        per_face = _geodesic_from(mesh, np.array([tip]))[base.faces].mean(axis=1)
    else:
        raise ValueError(f"unknown region rule {kind!r}")
    return np.flatnonzero((per_face >= rule["lo"]) & (per_face <= rule["hi"]))


def write_example(name: str, spec: dict, source: Path) -> None:
    folder = DATA / "examples" / name
    folder.mkdir(parents=True, exist_ok=True)
    meshes = DATA / "meshes"
    meshes.mkdir(exist_ok=True)
    base_file, base_text = spec["base"]
    acc_file, acc_text, material = spec["accessory"]
    for file in (base_file, acc_file):
        shutil.copyfile(source / file, meshes / file)
    ids = region_faces(meshes / base_file, meshes / acc_file, spec["region"])
    rule = " ".join(f"{k}={v}" for k, v in spec["region"].items())
    (folder / "region.txt").write_text(f"# made by data/scripts/make_examples.py: {rule}\n" + " ".join(map(str, ids)) + "\n")
    example = {
        "base": {"mesh": f"../../meshes/{base_file}", "text": base_text},
        "accessory": {"mesh": f"../../meshes/{acc_file}", "text": acc_text, "material": material},
        "region": "region.txt",
    }
    (folder / "example.yaml").write_text(yaml.safe_dump(example, sort_keys=False))
    print(f"{name}: {len(ids)} region faces")


def capsule_finger(radius: float, length: float) -> trimesh.Trimesh:
    capsule = trimesh.creation.capsule(height=length, radius=radius, count=[48, 24])
    vertices, faces = trimesh.remesh.subdivide_to_size(capsule.vertices, capsule.faces, max_edge=0.25 * radius)
    return trimesh.Trimesh(vertices, faces)


def write_procedural(name: str, base: trimesh.Trimesh, accessory: trimesh.Trimesh, axis: np.ndarray,
                     offset: float, half_width: float, texts: tuple[str, str, str]) -> None:
    folder = DATA / "examples" / name
    folder.mkdir(parents=True, exist_ok=True)
    base.export(folder / "base.obj")
    accessory.export(folder / "accessory.obj")
    loaded = load_mesh(folder / "base.obj")
    centroids = loaded.vertices[loaded.faces].mean(axis=1)
    ids = np.flatnonzero(np.abs(centroids @ axis - offset) < half_width)
    (folder / "region.txt").write_text(
        f"# made by data/scripts/make_examples.py: slab axis={axis.tolist()} offset={offset} half_width={half_width}\n"
        + " ".join(map(str, ids)) + "\n"
    )
    example = {
        "base": {"mesh": "base.obj", "text": texts[0]},
        "accessory": {"mesh": "accessory.obj", "text": texts[1], "material": texts[2]},
        "region": "region.txt",
    }
    (folder / "example.yaml").write_text(yaml.safe_dump(example, sort_keys=False))
    print(f"{name}: {len(ids)} region faces")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--source", type=Path, default=ROOT.parent / "shared" / "data" / "meshes")
    args = parser.parse_args()
    for name, spec in EXAMPLES.items():
        write_example(name, spec, args.source)
    # procedural: a torus ring on a capsule finger (units: finger radius 1), and a tilted one
    finger = capsule_finger(1.0, 6.0)
    ring = trimesh.creation.torus(major_radius=1.35, minor_radius=0.22, major_sections=48, minor_sections=16)
    write_procedural("torus_capsule", finger, ring, np.array([0.0, 0.0, 1.0]), 1.0, 0.45,
                     ("a finger", "a ring", "steel"))
    tilt = trimesh.transformations.rotation_matrix(np.radians(30), [1, 0, 0])
    ring_tilted = ring.copy()
    ring_tilted.apply_transform(tilt)
    ring_tilted.apply_translation([4.0, 0.0, 0.0])
    write_procedural("torus_capsule_tilted", finger, ring_tilted, np.array([0.0, 0.0, 1.0]), -1.0, 0.45,
                     ("a finger", "a ring", "steel"))


if __name__ == "__main__":
    main()
