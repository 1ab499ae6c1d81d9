# A rigged, animated glTF base and a textured glTF accessory: scene.glb keeps both files whole and binds the
# hat to the robot's skeleton (conf/rig), so it follows every animation of the file.
base:
  mesh: ../../meshes/base_body_robotexpressive.glb
  text: a cartoon robot
accessory:
  mesh: ../../meshes/acc_hat_tophat_hubs.glb
  text: a black top hat
  material: felt
region: {group: Head_3}   # a glTF node name: the robot's head shell
