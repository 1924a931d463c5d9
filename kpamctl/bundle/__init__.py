"""Replay bundles (``.kpam.zip``): everything one ``kpamctl plan`` run used, and the rerun that
says whether it reproduces.

A bundle holds:

- ``manifest.json``: format, versions (kpamctl, Python, platform, numpy, scipy, pin, coal,
  toppra, qpsolvers, clarabel, torch, onnxruntime), the command line, which files are what, sha256 of each,
  the restart that produced the result and the attempts the planner made (grasp rank, route,
  SQP iterations; see :class:`kpamctl.plan.seeds.PlanControl`), and the result's status;
- ``spec/…``: the spec file and every file it names (a solver profile given by path, a user URDF
  and its package folders, scene meshes), at their paths relative to a common folder;
- ``resolved/``: the robot's URDF as loaded (built-in ones too), the scene as world poses and
  parameters, the solver profile as read — so a changed installation shows up by name;
- ``input/``: the RGBD frame (``plan --rgbd``) or the object file (``plan --object``);
- ``perception/object.npz``: the object model the planner got, exactly (keypoints, walls and
  envelope grids, mesh, confidences, expected errors, pieces) — perception outputs;
- ``seeds/seed.npy``: the ``--seed-trajectory`` rows, if any;
- ``result/report.json`` and ``result/trajectory.json`` (when a plan was found).

:func:`replay_bundle` plans again from the bundled spec and object model with the recorded
restart, seed and attempts, with no wall clock in the loop (a deadline cut short under load is
replayed by its iteration count), and compares the trajectory to 1e-9 (times, joints, gripper,
grasp). Perception is rerun from the bundled frame and compared, but planning uses the recorded
outputs: CPU inference is not bit-exact from run to run (keypoints differ at the µm level).
Never reads ground truth.

A bundle is a file people send each other, so :func:`read_bundle` trusts nothing in it: the
manifest is read first and checked field by field, only the members it lists are inflated (each
and all together within the limits of :mod:`kpamctl.limits`), every member name must be a safe
relative path, and the members replay parses are checked as ``plan`` writes them; anything else
is an input error (exit 3) before a byte is written. Replay writes only inside its temporary
folder, each target resolved there again.
"""

from kpamctl.bundle.names import (BUNDLE_FORMAT, FRAME_TARGET, INPUT_KEYS, MANIFEST, OBJECT_MEMBER, PROFILE_MEMBER,
                                  REPORT_MEMBER, SCENE_MEMBER, SEED_MEMBER, TRAJECTORY_MEMBER, unsafe_name_reason)
from kpamctl.bundle.read import Bundle, read_bundle
from kpamctl.bundle.replay import IDENTICAL_TOL, PERCEPTION_TOL, ReplayReport, replay_bundle
from kpamctl.bundle.write import VERSION_PACKAGES, RunRecord, resolved_scene, spec_files, versions, write_bundle

__all__ = ["BUNDLE_FORMAT", "FRAME_TARGET", "IDENTICAL_TOL", "INPUT_KEYS", "MANIFEST", "OBJECT_MEMBER", "PERCEPTION_TOL",
           "PROFILE_MEMBER", "REPORT_MEMBER", "SCENE_MEMBER", "SEED_MEMBER", "TRAJECTORY_MEMBER", "VERSION_PACKAGES",
           "Bundle", "ReplayReport", "RunRecord", "read_bundle", "replay_bundle", "resolved_scene", "spec_files",
           "unsafe_name_reason", "versions", "write_bundle"]
