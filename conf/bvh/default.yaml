# Which BVH answers the closest-point and segment queries of every stage (meshon/geometry/backend.py).
defaults:
  - schema   # meshon.geometry.backend:BVHConfig
  - _self_

backend: embree   # embree: Open3D's RaycastingScene, multi-threaded CPU | warp: NVIDIA Warp's wp.Mesh (pip install 'meshon[gpu]')
device: ${device} # warp only: auto (cuda when Warp sees a GPU, else cpu) | cpu | cuda | cuda:<n>; the run's device
threads: 0        # embree only: query threads (0 = all cores)
