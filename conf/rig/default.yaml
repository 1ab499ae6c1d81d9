# scene.glb of a rigged base (a glTF with skins or animations): the fitted accessories bound to its skeleton.
defaults:
  - schema   # meshon.rig.config:RigConfig
  - _self_

bind: auto                 # auto: when the base is rigged | true: required (error otherwise) | false: never
max_influences: 4          # base nodes moving each accessory vertex (skin weights transferred from the closest base point)
frames_per_animation: 8    # poses checked per base animation (metrics.json "rig"); 0 skips the check
near: 0.05                 # watch the accessory vertices this close to the base at rest (fraction of the base diagonal)
rigid_follow: true         # a rigid fit (no Step 4, or Step 4 kept Step 3's shape) follows ONE blend of the nodes under
                           # its vertices within `near`, so it moves by one transform and never bends;
                           # false: per vertex, each vertex the blend of the surface point under it (as a deformed fit)
