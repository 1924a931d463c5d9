# Franka Panda variant of mug_on_rack.yaml. Hang a never-seen mug on a rack by its handle (kPAM-SC, "mug on rack").
# The peg points at the robot (-x) and rises 10 degrees; the handle loop goes 3 cm over the peg tip.
# The peg is a 6 mm wire (mug-tree style): the procedural mugs' handle holes leave a straight line
# through them 6-14 mm of room at 32^3 voxels; a 12 mm peg with 3 mm clearance fits 11 of 20.
version: 1
task: mug_on_rack
description: Pick a mug from the table and hang it by its handle on the rack's peg.
category: mug
keypoints: [bottom_center, top_center, handle_center]
robot: panda
start: {q: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]}   # franka_ros "ready" pose

scene:
  table:
    box: {size: [0.9, 1.2, 0.04]}
    pose: {xyz: [0.65, 0.0, -0.02]}
  rack:
    rack:
      base: {size: [0.16, 0.16, 0.02]}
      post: {radius: 0.012, height: 0.32}
      pegs:
        - {height: 0.22, length: 0.10, radius: 0.003, yaw_deg: 180, tilt_deg: 10}
    pose: {xyz: [0.62, 0.32, 0.0]}

workspace: {min: [0.45, -0.30, 0.0], max: [0.70, 0.05, 0.20]}

grasp: {approach: top_down, pregrasp_offset: 0.10}

place:
  # slide the handle onto the peg along its axis (towards the post, down 10 degrees): a horizontal
  # slide would move the handle 5 mm off the rising peg's axis over the last 3 cm. 10 cm, so that
  # before the slide the mug's body (up to 5.5 cm past the handle along the peg) is clear of the
  # peg's tip by the global clearance
  approach: {direction: [0.9848, 0, -0.1736], distance: 0.10}
  constraints:
    # handle centre on the peg, 3 cm in from its tip (offset along the peg's own x axis): within
    # 8 mm across the peg, and anywhere from 0.5 to 5.5 cm in from the tip along it (the peg runs
    # along world x, rising 10 degrees; where on the peg the handle hangs does not matter)
    - {type: point_to_point, keypoint: handle_center, target: rack.peg_tip, offset: [-0.03, 0, 0], tolerance: [0.025, 0.008, 0.008]}
    # mug body hangs in the vertical plane across the peg, roughly upright
    - {type: point_to_plane, keypoint: top_center, target: rack.peg_tip, offset: [-0.03, 0, 0], plane_normal: [1, 0, 0], tolerance: 0.02}
    - {type: keypoint_axis_alignment, from: bottom_center, to: top_center, target_axis: [0, 0, 1], tolerance_deg: 30}
    # the handle loop around the peg: 2 mm (the global 1 cm would not fit through any handle)
    - {type: clearance, between: [object, rack], min_distance: 0.002}
  costs:
    - {type: point_to_plane, keypoint: bottom_center, target: rack.peg_tip, plane_normal: [1, 0, 0], weight: 1.0}

clearance: {min_distance: 0.01}
trajectory: {knots: 30, profile: sqp_default}
