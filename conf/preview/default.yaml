# preview.png of every compose output: the composition from 4 views, framed on the fitted accessory.
defaults:
  - schema   # meshon.render.config:RenderConfig
  - _self_

width: 512                 # pixels per view (the image is 2 x 2 views)
height: 512
views: 4
azimuth_offset: 30.0       # degrees; view k at azimuth_offset + 90 k around `up` (0 = facing `front`)
elevation: 15.0
fov: 40.0
margin: 1.6                # the accessory's bounding sphere fills 1/1.6 of the view: some base around it
up: [0.0, 1.0, 0.0]        # the files' up axis (OBJ/glTF convention)
front: [0.0, 0.0, 1.0]
albedo: [0.75, 0.45]       # base, accessory (darker, so it stands out)
ambient: 0.25
background: 1.0
threads: 0
