# Turn a never-seen mug upside down onto a shelf (a reorienting task, YAML only): taken across its
# body from the side, turned over by the wrist, and stood on its rim near the front of the board.
# Lengths in metres, angles as each field says.
version: 1
task: mug_upside_down_on_shelf
description: Pick a mug from the table and stand it upside down on the shelf, near its front edge.
category: mug
keypoints: [bottom_center, top_center, handle_center]
robot: iiwa14_wsg50
start: {q: [0.0, 0.4, 0.0, -1.4, 0.0, 1.3, 0.0]}

scene:
  table:
    box: {size: [0.9, 1.2, 0.04]}
    pose: {xyz: [0.65, 0.0, -0.02]}
  # a free-standing shelf: one board 10 cm up between two sides, open in front (towards the
  # robot, -x) and underneath, so that the level wrist behind a mug turned over on it passes in
  # front of the board's edge, below its top
  shelf:
    shelf: {width: 0.44, depth: 0.24, boards: [0.10], board_thickness: 0.02, side_height: 0.22}
    pose: {xyz: [0.64, 0.34, 0.0]}

workspace: {min: [0.45, -0.30, 0.0], max: [0.70, 0.05, 0.20]}

# a rim grasp from above cannot turn the mug over: take it across the body from the side
grasp: {approach: side, pregrasp_offset: 0.10}

place:
  approach: {direction: [0, 0, -1], distance: 0.06}   # lowered onto the board from above
  constraints:
    # upside down: the bottom -> top axis pointing down, within 6 degrees (the rim's low side then
    # drops at most 5 mm below its centre for a 10 cm rim)
    - {type: keypoint_axis_alignment, from: bottom_center, to: top_center, target_axis: [0, 0, -1], tolerance_deg: 6}
    # released with the rim's centre 10-30 mm above the board (short mugs are held close to the rim,
    # so the fingers need the room), 4-8 cm in from the front edge, within 4 cm of the middle along it
    - {type: point_to_point, keypoint: top_center, target: shelf.front_edge, offset: [0.06, 0, 0.02], tolerance: [0.02, 0.04, 0.01]}
    # standing on the board: the lowest point of the mug (its rim) within 3 cm above it (the
    # release band's top) and none of it below
    - {type: support, plane: shelf.front_edge, tolerance: 0.03}

# while it is turned over, the mug stays well above the table: both ends of its axis 7-7.5 cm up
# (a body up to 6.5 cm in radius then clears the table by the clearance)
transfer:
  constraints:
    - {type: point_to_plane, keypoint: bottom_center, target: [0, 0, 0.075], plane_normal: [0, 0, 1], tolerance: 0.005, side: above}
    - {type: point_to_plane, keypoint: top_center, target: [0, 0, 0.075], plane_normal: [0, 0, 1], tolerance: 0.005, side: above}

# the fingers hold the body a little below the rim (a side grasp must clear the table by 1 cm), so
# with the mug turned over they come down close to the board: 5 mm of clearance between them
clearance:
  min_distance: 0.01
  pairs:
    - {between: [robot, shelf], min_distance: 0.005}
trajectory: {knots: 40, profile: sqp_reorient}
