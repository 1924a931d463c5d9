"""Every limit kpamctl puts on its inputs, in one place (listed for users in docs/limits.md).

Each limit is where the input enters; going past it is a located input error (exit 3) naming the
field and the limit, never a Python error deeper down and never a run that eats the machine. The
values are sized to hold every file kpamctl itself writes with a wide margin (measured sizes are in
docs/limits.md) while keeping a hostile file of a few kB to a few seconds and a few hundred MB.
"""

from __future__ import annotations

# ------------------------------------------------------------------------------ YAML and JSON text
MAX_SPEC_BYTES = 256 << 10
"""Bytes: a task spec, solver profile or kPAM config (the shipped specs are 2–5 kB; PyYAML reads
15–40k values a second, and 1 MB of small numbers took 26 s and 360 MB to validate)."""
MAX_DOCUMENT_BYTES = 32 << 20
"""Bytes: a trajectory or object JSON file (a `plan --rgbd` trajectory with its embedded spec,
object and observed points is 170 kB; one of MAX_KNOTS knots about 3 MB)."""
MAX_YAML_NODES = 250_000
"""Values in one YAML/JSON document after alias expansion (an alias bomb of 2 kB has 10⁷; a 7 kB
file expanding to 10⁶ took 6 s and 270 MB to load, 21 s and 1 GB at depth 95; a trajectory has
about 12 values a knot, 130 000 at MAX_KNOTS)."""
MAX_YAML_ALIASES = 1_000
"""Alias uses (``*name``) in one YAML document (the shipped specs use none)."""
MAX_YAML_DEPTH = 32
"""Nesting depth of lists and mappings in one YAML/JSON document (a spec and a trajectory nest 6
deep; loading costs time and memory per value in proportion to its depth)."""
MAX_INTEGER_DIGITS = 30
"""Digits of an integer literal: larger ones are not a count or an index of anything."""

# ------------------------------------------------------------------------------ bundles (.kpam.zip)
MAX_BUNDLE_MEMBERS = 10_000
"""Members in one bundle (a bundle with a user robot and its meshes has tens)."""
MAX_BUNDLE_MEMBER_BYTES = 128 << 20
"""Bytes of one bundle member once inflated (a 640×480 frame is about 2 MB)."""
MAX_BUNDLE_TOTAL_BYTES = 256 << 20
"""Bytes of all the members a bundle lists, once inflated."""
MAX_BUNDLE_MANIFEST_BYTES = 4 << 20
"""Bytes of a bundle's manifest.json once inflated (a plan's is about 2 kB; listing
MAX_BUNDLE_MEMBERS members takes about 1 MB)."""

# ------------------------------------------------------------------------------ arrays and grids
MAX_GRID_VOXELS = 64 ** 3
"""Cells of an object file's occupancy grid (perception writes 32³-sized grids; at 64³ a mug has
1.7 mm voxels and `plan` takes 6–9 s, at 96³ 13–18 s). Every other array of an object file holds
at most 8 × this many bytes."""
MAX_OBJECT_PIECES = 2048
"""Box pieces of the exact cover of an object file's occupancy grid (a mug on 64³ needs 350–1100,
a 32³ perception grid tens to hundreds; scattered voxels need one each, and each costs planning
time: 2000 pieces plan in about 10 s)."""
VOXEL_SIZE_RANGE_M = (0.0005, 0.1)
"""Metres: the voxel edge of an object file's occupancy grid (perception uses 6 and 12.5 mm)."""
MAX_OBJECT_GRASPS = 100
"""Grasps an object file may list (the planner tries each with IK: 30 ms apiece when unreachable)."""
OBJECT_SIZE_SLACK = 1.5
"""An object file's occupied voxels (or mesh) span at most this times its category's largest
plausible size (``Category.extent_m``; 0.30 m for a mug, 0.54 m for a shoe)."""
MAX_KNOTS = 10_000
"""Knots in a trajectory or a seed trajectory (a plan has about 40)."""
MAX_TRAJECTORY_S = 300.0
"""Seconds: the time of a trajectory's last knot (a plan lasts 5–30 s; `simulate` runs about 4
simulated seconds per wall-clock second, so 300 s take about 75 s)."""
MAX_FRAME_PIXELS = 4096 * 4096
"""Pixels of an RGBD frame (or a synthetic camera): 16.7 megapixels (`synth` renders one in 8 s,
1.6 GB, a 185 MB file)."""
FOCAL_LENGTH_RANGE_PX = (1.0, 1e5)
"""Pixels: the focal lengths fx, fy of a frame's or a synthetic camera's intrinsics (the default
camera has 525; 1 px is a 179° field of view on a 640-pixel image)."""
MAX_COORDINATE_M = 1_000.0
"""Metres: the largest magnitude of a position anywhere in the world (poses, keypoints, origins)."""

# ------------------------------------------------------------------------------ truth files (judges)
MAX_TRUTH_TRIANGLES = 2_000_000
"""Triangles of a truth file's mesh (procedural objects have about 10⁴)."""
MAX_TRUTH_VOXELS = 160 ** 3
"""Cells of the judges' 2.5 mm grid over the true object (a 0.3 m shoe needs about 3·10⁵)."""
