# Which BVH answers the closest-point and segment queries of every stage (meshon/geometry/backend.py).
defaults:
  - schema   # meshon.geometry.backend:BVHConfig
  - _self_

backend: auto     # auto: fcpw where it is installed (x86-64, macOS), else embree | fcpw: FCPW's closest points (every core),
                  # Embree's rays | embree: Open3D's RaycastingScene, multi-threaded CPU | warp: NVIDIA Warp's wp.Mesh (pip install 'meshon[gpu]')
device: ${device} # warp only: auto (cuda when Warp sees a GPU, else cpu) | cpu | cuda | cuda:<n>; the run's device
threads: 0        # Embree's query threads (0 = all cores); FCPW's closest points always use every core
