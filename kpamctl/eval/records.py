"""The records of ``kpamctl eval``: one trial's result, a campaign's summary, the outcome classes."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from kpamctl.outcomes import Outcome

UNUSABLE = Outcome.UNUSABLE_MESH
"""Outcome of a real-mesh trial whose mesh the intake refused (or that no view of the scene shows)."""
OUTCOMES = tuple(Outcome)
GRASP_CHECKS = ("grasp", "hold")
"""Pre-flight checks whose failure is a grasp failure (no grasp, or none that holds the object)."""
TRIAL_VERSION = 5


@dataclass
class TrialResult:
    """One trial of one geometry: its outcome, why, and what was measured (m, s, mm)."""

    seed: int
    geometry: str
    outcome: str
    reason: str = ""
    kp_err_mm: dict[str, float] = field(default_factory=dict)
    times_s: dict[str, float] = field(default_factory=dict)
    plan_status: str = ""
    route: str = ""
    violated: list[str] = field(default_factory=list)
    true_min_clearance: dict[str, Any] = field(default_factory=dict)
    place: dict[str, bool] = field(default_factory=dict)
    grasp: dict[str, float] = field(default_factory=dict)
    grasp_angle_deg: float | None = None
    margin_shortfalls: list[str] = field(default_factory=list)
    """Pairs with the true object closer than the spec's clearance but not touching (see _margin_only)."""
    trajectory: str = ""
    page: str = ""
    physics: dict[str, Any] | None = None
    config: dict[str, Any] = field(default_factory=dict)
    mesh: str = ""
    """Real-mesh trials: the mesh's name (file stem); "" for a procedural instance."""
    placement: int | None = None
    """Real-mesh trials: the placement index (the seed is :func:`kpamctl.eval.mesh_set.placement_seed`)."""
    repairs: str = ""
    """Real-mesh trials: the mesh intake's one-line repair report ("" when the mesh needed none)."""
    family: str = ""
    """Procedural trials: the instance's design family (its ``family`` parameter; "" when its
    generator records none)."""

    @property
    def success(self) -> bool:
        return self.outcome == Outcome.SUCCESS


@dataclass
class EvalSummary:
    """Per geometry: counts by outcome, success rate, perception and time figures; the table."""

    task: str
    n: int
    geometries: list[str]
    rows: dict[str, dict[str, Any]]
    trials: dict[str, list[TrialResult]]
    table_path: Path
    summary_path: Path
    mesh_rows: dict[str, dict[str, Any]] | None = None
    """Real-mesh runs: per mesh name, its row (:func:`summarise_meshes`); None for instances."""
    meshes_dir: str | None = None
    placements: int | None = None
    family_rows: dict[str, dict[str, Any]] | None = None
    """Procedural runs: per design family, its row (:func:`kpamctl.eval.summary.summarise_families`)."""
    world: str | None = None
    """Procedural runs: the synthetic world of the instances."""

    def last_line(self) -> str:
        """``task=… n=… success=…`` for kPAM-SC's own geometry (the first requested)."""
        g = self.geometries[0]
        row = self.rows[g]
        line = f"task={self.task} n={self.n} success={row['success_rate']:.3f} geometry={g}"
        if self.mesh_rows is not None:
            line += f" meshes={len(self.mesh_rows)}"
        if row.get("physics_success_rate") is not None:
            line += f" physics_success={row['physics_success_rate']:.3f}"
        return line
