"""Errors kpamctl raises on purpose, each with the process exit code the CLI maps it to.

Exit codes (documented in README.md and used by every command):
0 ok, 1 internal error, 2 usage error, 3 invalid spec or input file, 4 no feasible plan,
5 a replayed run did not reproduce its bundle (``kpamctl replay``).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from enum import IntEnum


class ExitCode(IntEnum):
    """Process exit codes of the ``kpamctl`` command."""

    OK = 0
    INTERNAL = 1
    USAGE = 2
    INVALID_INPUT = 3
    INFEASIBLE = 4
    REPLAY_DIFFERS = 5


@dataclass(frozen=True)
class Diagnostic:
    """One located problem in an input file.

    ``line`` and ``column`` are 1-based; ``path`` is a JSONPath-like location inside the document
    (``$`` is the root, e.g. ``$.place.constraints[0].tolerance``).
    """

    file: str
    line: int
    column: int
    path: str
    message: str

    def format(self) -> str:
        """The compiler-style one-line form ``FILE:LINE:COL: error: PATH: MESSAGE``."""
        return f"{self.file}:{self.line}:{self.column}: error: {self.path}: {self.message}"

    def to_dict(self) -> dict:
        return asdict(self)


class KpamError(Exception):
    """Base of every error kpamctl raises deliberately; ``exit_code`` is what the CLI returns."""

    exit_code: ExitCode = ExitCode.INTERNAL


class InputError(KpamError):
    """An input file (spec, frame, object, URDF, mesh, …) is missing, unreadable or invalid."""

    exit_code = ExitCode.INVALID_INPUT


class SpecError(InputError):
    """A document failed validation; carries every diagnostic found in it, in file order."""

    def __init__(self, diagnostics: list[Diagnostic]):
        self.diagnostics = sorted(diagnostics, key=lambda d: (d.file, d.line, d.column, d.path))
        super().__init__("\n".join(d.format() for d in self.diagnostics))


class FrameError(InputError):
    """An RGBD frame file is malformed (shapes, dtypes, units, intrinsics, pose)."""


class GeometryError(InputError):
    """Geometry given as input cannot be used (unparsable URDF, empty mesh, NaN pose, …)."""


class PlanningFailed(KpamError):
    """No feasible plan was found (or the problem is infeasible before optimising)."""

    exit_code = ExitCode.INFEASIBLE


class PreflightError(PlanningFailed):
    """A pre-flight check proved the task infeasible before any optimisation (exit 4).

    ``check`` names the check (``start_limits``, ``start_collision``, ``reach``, ``container``, ``hold``,
    ``grasp``, ``path``), ``hint`` says what to change, ``term`` is the spec term it concerns (its label,
    e.g. ``containment $.place.constraints[2]``) or empty, ``details`` the measured numbers (SI units)."""

    def __init__(self, check: str, message: str, *, hint: str = "", term: str = "", details: dict | None = None):
        self.check, self.message, self.hint, self.term = check, message, hint, term
        self.details = dict(details or {})
        super().__init__(check, message)  # both, so that it pickles (restarts in worker processes)

    def __str__(self) -> str:
        return self.message

    def to_dict(self) -> dict:
        return {"status": "preflight_failed", "check": self.check, "message": str(self), "hint": self.hint,
                "term": self.term, "details": self.details}


class ReplayMismatch(KpamError):
    """``kpamctl replay``: the rerun did not reproduce the bundled result (exit 5)."""

    exit_code = ExitCode.REPLAY_DIFFERS
