# Put a never-seen mug upright on a shelf board (kPAM's "mug on shelf";
# a fourth task written in YAML only — docs/tutorial-add-a-task.md walks through it).
version: 1
task: mug_on_shelf
description: Pick a mug from the table and stand it upright in the middle of the shelf board.
category: mug
keypoints: [bottom_center, top_center, handle_center]
robot: iiwa14_wsg50
start: {q: [0.0, 0.4, 0.0, -1.4, 0.0, 1.3, 0.0]}

scene:
  table:
    box: {size: [0.9, 1.2, 0.04]}
    pose: {xyz: [0.65, 0.0, -0.02]}
  shelf:
    shelf: {width: 0.40, depth: 0.30, boards: [0.10], board_thickness: 0.02, side_height: 0.24}
    pose: {xyz: [0.58, 0.36, 0.0]}

workspace: {min: [0.45, -0.30, 0.0], max: [0.70, 0.05, 0.20]}

grasp: {approach: top_down, pregrasp_offset: 0.10}

place:
  approach: {direction: [0, 0, -1], distance: 0.08}   # lower onto the board from above
  constraints:
    # bottom 12 mm above the board's centre (released from there), within 1.5 cm in the board plane
    - {type: point_to_point, keypoint: bottom_center, target: shelf.board_center, offset: [0, 0, 0.012], tolerance: [0.015, 0.015, 0.005]}
    # upright
    - {type: keypoint_axis_alignment, from: bottom_center, to: top_center, target_axis: [0, 0, 1], tolerance_deg: 5}
    # standing on the board: the lowest point of the mug within 2 cm above it
    - {type: support, plane: shelf.board_center, tolerance: 0.02}
  costs:
    # centred on the board (the box tolerance above is the hard bound; this is where it aims)
    - {type: point_to_plane, keypoint: bottom_center, target: shelf.board_center, plane_normal: [1, 0, 0], weight: 1.0}
    - {type: point_to_plane, keypoint: bottom_center, target: shelf.board_center, plane_normal: [0, 1, 0], weight: 1.0}

clearance: {min_distance: 0.01}
trajectory: {knots: 30, profile: sqp_default}
