# Franka Panda variant of mug_in_box.yaml. Put a never-seen mug upright into a box, handle aligned with the box's x axis, without touching
# the walls (kPAM-SC, "mug in a container"). Lengths in metres, angles as each field says.
version: 1
task: mug_in_box
description: Pick a mug from the table and place it upright inside the box, handle along the box's x axis.
category: mug
keypoints: [bottom_center, top_center, handle_center]
robot: panda
start: {q: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]}   # franka_ros "ready" pose

scene:
  table:
    box: {size: [0.9, 1.2, 0.04]}
    pose: {xyz: [0.65, 0.0, -0.02]}
  container:
    container: {inner: [0.24, 0.24, 0.10], wall: 0.008}
    pose: {xyz: [0.55, 0.35, 0.0]}

workspace: {min: [0.45, -0.30, 0.0], max: [0.70, 0.05, 0.20]}

grasp: {approach: top_down, pregrasp_offset: 0.10}

place:
  approach: {direction: [0, 0, -1], distance: 0.10}   # lower straight down into the box
  constraints:
    # bottom 15 mm above the box floor (released from there), within 5 mm
    - {type: point_to_point, keypoint: bottom_center, target: container.floor_center, offset: [0, 0, 0.015], tolerance: 0.005}
    # upright
    - {type: keypoint_axis_alignment, from: bottom_center, to: top_center, target_axis: [0, 0, 1], tolerance_deg: 5}
    # all of the mug inside the box (between its walls, above its floor), 5 mm from them
    - {type: containment, container: container, margin: 0.005}
  costs:
    # handle in the box's x-z plane through its centre
    - {type: point_to_plane, keypoint: handle_center, target: container.center, plane_normal: [0, 1, 0], weight: 1.0}

clearance: {min_distance: 0.01}
trajectory: {knots: 30, profile: sqp_default}
