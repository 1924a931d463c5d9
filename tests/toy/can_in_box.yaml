# The tutorial's task for the toy category: a can upright into the box.
version: 1
task: can_in_box
description: Pick a can from the table and place it upright inside the box.
category: can
keypoints: [bottom_center, top_center]
robot: iiwa14_wsg50
start: {q: [0.0, 0.4, 0.0, -1.4, 0.0, 1.3, 0.0]}
scene:
  table:
    box: {size: [0.9, 1.2, 0.04]}
    pose: {xyz: [0.65, 0.0, -0.02]}
  container:
    container: {inner: [0.24, 0.24, 0.12], wall: 0.008}
    pose: {xyz: [0.55, 0.35, 0.0]}
workspace: {min: [0.45, -0.30, 0.0], max: [0.70, 0.05, 0.20]}
grasp: {approach: top_down, pregrasp_offset: 0.10}
place:
  approach: {direction: [0, 0, -1], distance: 0.10}
  constraints:
    - {type: point_to_point, keypoint: bottom_center, target: container.floor_center, offset: [0, 0, 0.015], tolerance: 0.005}
    - {type: keypoint_axis_alignment, from: bottom_center, to: top_center, target_axis: [0, 0, 1], tolerance_deg: 5}
    - {type: containment, container: container, margin: 0.005}
clearance: {min_distance: 0.01}
trajectory: {knots: 30, profile: sqp_default}
