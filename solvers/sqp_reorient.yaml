name: sqp_reorient
description: >
  sqp_default with a 30 s budget for tasks that turn the object over: side grasps are sampled with
  four approaches each, and the turn's place pose and path take more SQP rounds to find.
sqp:
  max_iterations: 60
  max_penalty_rounds: 5
  penalty_initial: 100.0
  penalty_factor: 10.0
  constraint_tolerance: 1.0e-4
  cost_tolerance: 2.0e-3
  step_tolerance: 1.0e-4
  time_limit_s: 30.0
trust_region:
  initial: 0.1
  min: 1.0e-4
  max: 1.0
  expand: 2.0
  shrink: 0.5
  accept_ratio: 0.1
  expand_ratio: 0.75
collision:
  query_margin: 0.02
  swept: true
qp:
  solver: clarabel
  options:
    direct_solve_method: qdldl
