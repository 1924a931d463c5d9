# Put a never-seen shoe on a shelf board, sole down, pointing along the shelf (kPAM-SC, "shoe on shelf").
version: 1
task: shoe_on_shelf
description: Pick a shoe from the table and put it on the shelf board, sole on the board, toe along +y.
category: shoe
keypoints: [toe, heel_bottom, heel_top, tongue]
robot: iiwa14_wsg50
start: {q: [0.0, 0.4, 0.0, -1.4, 0.0, 1.3, 0.0]}

scene:
  table:
    box: {size: [0.9, 1.2, 0.04]}
    pose: {xyz: [0.65, 0.0, -0.02]}
  shelf:
    shelf: {width: 0.50, depth: 0.32, boards: [0.12], board_thickness: 0.02, side_height: 0.30}
    pose: {xyz: [0.62, 0.38, 0.0]}

# where shoes start: a shoe reaches up to 0.17 m from its centre, so centres stay at y ≤ -0.05 to keep
# it clear of the shelf's near side wall (y = 0.12 to 0.14); x ≤ 0.72 keeps the heel within reach
workspace: {min: [0.45, -0.32, 0.0], max: [0.72, -0.05, 0.20]}

grasp: {approach: top_down, pregrasp_offset: 0.10}

place:
  # lower onto the board from 20 cm above: the transfer then carries the shoe over the shelf's 0.30 m
  # side wall with room for a perceived shoe up to ~1 cm shorter than the true one
  approach: {direction: [0, 0, -1], distance: 0.20}
  constraints:
    # sole on the board: lowest point of the shoe within 3 cm above it, released from there (the
    # clearance keeps it at least 1 cm off; the support cost below brings it down towards that; the
    # true sole of a perceived shoe turned onto the board lands up to ~5 mm off the planned one)
    - {type: support, plane: shelf.board_center, tolerance: 0.03}
    # heel-to-toe along the shelf (+y), level
    - {type: keypoint_axis_alignment, from: heel_bottom, to: toe, target_axis: [0, 1, 0], tolerance_deg: 10}
    # upright: heel counter above the heel
    - {type: keypoint_axis_alignment, from: heel_bottom, to: heel_top, target_axis: [0, 0, 1], tolerance_deg: 35}
    # over the board, not beside it (the support plane has no edges): heel and toe within 6 cm of
    # the board's centre line (board 32 cm deep, a shoe at most 13 cm wide)
    - {type: point_to_plane, keypoint: toe, target: shelf.board_center, plane_normal: [1, 0, 0], tolerance: 0.06}
    - {type: point_to_plane, keypoint: heel_bottom, target: shelf.board_center, plane_normal: [1, 0, 0], tolerance: 0.06}
  costs:
    # as low as the clearance allows: without it the place drifts up to the tolerance's edge (towards
    # the start configuration the solver is regularised to), where a perceived sole a few
    # millimetres off the true one misses it
    - {type: support, plane: shelf.board_center, weight: 10.0}
    # heel-to-toe straight along the shelf: aim inside the 10° bound, not at its edge (perceived
    # keypoints are a few millimetres off: a degree or so over a shoe's length). At weight 1 the
    # path's smoothness still held the place at the bound's edge (seeds 2000018, -29: 9.7° and
    # 10.0° planned, over 10° for the true keypoints); at 10 they plan at 2–4°
    - {type: keypoint_axis_alignment, from: heel_bottom, to: toe, target_axis: [0, 1, 0], weight: 10.0}
    # centred on the board: heel and toe on the board's centre line (its y-z plane) ...
    - {type: point_to_plane, keypoint: toe, target: shelf.board_center, plane_normal: [1, 0, 0], weight: 1.0}
    - {type: point_to_plane, keypoint: heel_bottom, target: shelf.board_center, plane_normal: [1, 0, 0], weight: 1.0}
    # ... and heel and toe equally far either side of its middle (its x-z plane): the shoe centred
    # along the board, clear of both side walls (pulling the heel alone to the middle pushed the toe
    # into the far wall). At 0.5 the transfer's smoothness left shoes 1–2 cm from the near wall
    - {type: point_to_plane, keypoint: heel_bottom, target: shelf.board_center, plane_normal: [0, 1, 0], weight: 5.0}
    - {type: point_to_plane, keypoint: toe, target: shelf.board_center, plane_normal: [0, 1, 0], weight: 5.0}

clearance: {min_distance: 0.01}
trajectory: {knots: 30, profile: sqp_default}
