# mug_in_box with a path constraint: the mug is carried upright, within 15 degrees, all the way
# from the end of the lift to the start of the lowering into the box (a mug of coffee), and kept
# at least 5 cm above the table while carried. Lengths in metres, angles as each field says.
version: 1
task: mug_in_box_upright
description: Carry a mug upright (within 15 degrees, a mug of coffee) from the table into the box, handle along the box's x axis.
category: mug
keypoints: [bottom_center, top_center, handle_center]
robot: iiwa14_wsg50
start: {q: [0.0, 0.4, 0.0, -1.4, 0.0, 1.3, 0.0]}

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

transfer:
  constraints:
    # the bottom -> top axis within 15 degrees of vertical at every state of the carry
    - {type: keypoint_axis_alignment, from: bottom_center, to: top_center, target_axis: [0, 0, 1], tolerance_deg: 15}
    # the mug's bottom at least 5 cm above the table top while carried (one-sided bound)
    - {type: point_to_plane, keypoint: bottom_center, target: [0, 0, 0.05], plane_normal: [0, 0, 1], tolerance: 0.001, side: above}

clearance: {min_distance: 0.01}
trajectory: {knots: 30, profile: sqp_default}
