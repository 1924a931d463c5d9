"""What a two-pad grasp can hold: the finger pads' contact physics, shared by the planner's hold
check (:mod:`kpamctl.grasp.antipodal`) and the simulator's contact model
(:mod:`kpamctl.sim.contact_model`), so both argue from the same pad.

:data:`PAD` is the Schunk WSG 50 finger's rubber face (the URDF's collision box is 20 × 30 × 80 mm,
its 30 × 80 mm inner face the pad); another gripper's pad is the same rubber on its own face
(:func:`pad_of`, the face read from the URDF's finger collision geometry by
:meth:`kpamctl.grasp.hand.Hand.pad_physics`), and its grip forces are its
:class:`~kpamctl.robot.gripper.GripperSpec`'s. :data:`DEFAULT_GRIP_FORCE` and
:data:`MAX_GRIP_FORCE` are the WSG 50's, the defaults where no robot is given. Each value's source
is in docs/physics.md, "Contact parameters and their sources", and docs/robots.md. Units: metres,
newtons, pascals.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

GRAVITY = 9.81
"""m/s²."""
DEFAULT_GRIP_FORCE = 40.0
"""Clamping force (N) of the gripper, a common WSG 50 setting (its maximum is 80 N); the planner
checks grasps at it, and grips at least this hard."""
MAX_GRIP_FORCE = 80.0
"""The WSG 50's rated maximum gripping force (N), its data sheet's figure: the most a plan grips with."""


@dataclass(frozen=True)
class PadPhysics:
    """The rubber finger pad pressed against a rigid object."""

    mu: float = 1.0
    """Sliding friction coefficient of the pad rubber on the object: handbook values for rubber on
    dry, clean, hard surfaces are about 0.6–1.0, above 1 for soft elastomers on smooth ones (glazed
    ceramic, ABS); 1.0 for a glazed mug or a shoe's upper."""
    modulus: float = 3.6e6
    """Young's modulus E of the pad rubber (Pa): a Shore A 60 elastomer, E ≈ 3.6 MPa by Gent's
    relation E = 0.0981 (56 + 7.62336 S) / (0.137505 (254 − 2.54 S)) MPa at S = 60."""
    poisson: float = 0.5
    """Poisson's ratio of rubber (incompressible)."""
    surface_radius: float = 0.04
    """Radius of curvature R of the gripped surface (m): a mug's body (35–45 mm); a shoe's upper is
    curved on the same scale."""
    half_width: float = 0.015
    """Half the pad's narrow side (m): no contact patch is larger than this radius."""

    @property
    def effective_modulus(self) -> float:
        """E* = E / (1 − ν²) of the pad against a rigid object (Pa)."""
        return self.modulus / (1.0 - self.poisson ** 2)

    def patch_radius(self, grip_force: float) -> float:
        """Radius a (m) of a pad's contact patch at the normal force ``grip_force`` (N): Hertz's
        sphere-on-flat estimate a = (3 F R / (4 E*))^(1/3), at most the pad's half width. 40 N:
        a ≈ 6.3 mm."""
        F = max(float(grip_force), 0.0)
        a = (3.0 * F * self.surface_radius / (4.0 * self.effective_modulus)) ** (1.0 / 3.0)
        return min(a, self.half_width)

    def torsional(self, grip_force: float) -> float:
        """The torsional friction coefficient of one pad (m): the largest frictional torque of a
        uniform-pressure circular patch of radius a is (2/3)·μ·a·N. 40 N: ≈ 4.2 mm."""
        return 2.0 / 3.0 * self.mu * self.patch_radius(grip_force)

    def torsion_capacity(self, grip_force: float) -> float:
        """The largest torque (N·m) two pads pressing with ``grip_force`` (N) hold about the closing
        axis by their patches: 2 × torsional coefficient × F. 40 N: ≈ 0.34 N·m."""
        return 2.0 * self.torsional(grip_force) * grip_force

    def slide_capacity(self, grip_force: float) -> float:
        """The largest force (N) two pads pressing with ``grip_force`` (N) hold along their faces:
        2·μ·F."""
        return 2.0 * self.mu * grip_force


PAD = PadPhysics()
"""The WSG 50's pads."""


def pad_of(width: float, length: float) -> PadPhysics:
    """:data:`PAD`'s rubber on a pad face ``width`` × ``length`` (m): no contact patch is larger
    than half the narrower side. The WSG 50's 30 × 80 mm face gives :data:`PAD`; the Franka
    Hand's 17.5 × 18.5 mm rubber tip a patch of at most 8.75 mm."""
    if not (width > 0 and length > 0):
        raise ValueError(f"pad face must be > 0 m on both sides, got {width} × {length} m")
    return replace(PAD, half_width=min(float(width), float(length)) / 2)
