"""A warm planning service (``kpamctl serve``): plan requests over HTTP/JSON on localhost, with the
networks, the imports and the robot models loaded once.

Endpoints:

- ``GET /health``: ``{"ok": true, "version": …, "served": N}``.
- ``POST /plan`` with a JSON body ``{"spec": PATH}`` or ``{"spec_text": YAML}``, and
  ``{"rgbd": FRAME}`` (a frame.npz or a capture folder) or ``{"object": OBJECT_FILE}``; optional
  ``"output"`` (a path to write the trajectory to). Paths are the server's (it serves localhost);
  a ``spec_text`` resolves its relative paths from the server's working directory.

Every answer is JSON ``{"exit_code": C, "status": …, "message": …}`` with the exit classes of the
command line as HTTP statuses: 0 → 200 with ``"trajectory"`` (the trajectory.json document) and
``"report"``; 3 (bad input: the same located message ``kpamctl plan`` prints) → 400; 4 (no
feasible plan, or a pre-flight check: its name and hint) → 422; 1 (an internal error) → 500; a
malformed request (not JSON, unknown fields) → 400. A request that fails leaves the service
running. Requests are answered one at a time, in the order they arrive (a single-threaded
``http.server``): plans never interleave.
"""

from __future__ import annotations

import json
import tempfile
import time
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, HTTPServer
from pathlib import Path
from typing import Any

from kpamctl import __version__
from kpamctl.errors import ExitCode, KpamError, SpecError

MAX_REQUEST_BYTES = 1 << 20
"""A request body (the spec's text at most) larger than this is refused."""
FIELDS = {"spec", "spec_text", "rgbd", "object", "output"}

STATUS = {ExitCode.OK: HTTPStatus.OK, ExitCode.INVALID_INPUT: HTTPStatus.BAD_REQUEST,
          ExitCode.INFEASIBLE: HTTPStatus.UNPROCESSABLE_ENTITY, ExitCode.INTERNAL: HTTPStatus.INTERNAL_SERVER_ERROR}


class RequestError(Exception):
    """A malformed request (HTTP 400)."""


def _message(exc: KpamError) -> str:
    if isinstance(exc, SpecError):
        return "\n".join(d.format() for d in exc.diagnostics)
    return str(exc)


def plan_request(body: dict[str, Any]) -> tuple[int, dict[str, Any]]:
    """(exit code, answer) of one plan request (module docstring)."""
    from kpamctl.pipeline import run_plan

    unknown = set(body) - FIELDS
    if unknown:
        raise RequestError(f"unknown field(s) {', '.join(sorted(unknown))}; a plan request has {', '.join(sorted(FIELDS))}")
    if ("spec" in body) == ("spec_text" in body):
        raise RequestError("give exactly one of 'spec' (a path) and 'spec_text' (the YAML)")
    if ("rgbd" in body) == ("object" in body):
        raise RequestError("give exactly one of 'rgbd' (a frame or capture folder) and 'object' (an object file)")
    for key in ("spec", "spec_text", "rgbd", "object", "output"):
        if key in body and not isinstance(body[key], str):
            raise RequestError(f"'{key}' must be a string")
    with tempfile.TemporaryDirectory(prefix="kpamctl-serve-") as tmp:
        if "spec_text" in body:
            spec = Path.cwd() / f".kpamctl-request-{Path(tmp).name}.yaml"  # relative paths resolve from here
            spec.write_text(body["spec_text"], encoding="utf-8")
        else:
            spec = Path(body["spec"])
        try:
            run = run_plan(spec, rgbd=Path(body["rgbd"]) if "rgbd" in body else None,
                           object_file=Path(body["object"]) if "object" in body else None,
                           command={"command": "serve", **{k: v for k, v in body.items() if k != "spec_text"}}).record
        finally:
            if "spec_text" in body:
                spec.unlink(missing_ok=True)
    if run.error is not None:
        err = run.error
        return ExitCode.INFEASIBLE, {"status": "preflight_failed", "message": str(err), "check": err.check,
                                     "hint": err.hint, "term": err.term}
    assert run.result is not None
    result = run.result
    answer: dict[str, Any] = {"status": result.report.status, "message": result.report.message,
                              "report": result.report.to_dict()}
    if result.trajectory is None:
        return ExitCode.INFEASIBLE, answer
    if "output" in body:
        from kpamctl.plan.trajectory import save_trajectory

        save_trajectory(result.trajectory, body["output"])
    answer["trajectory"] = result.trajectory.to_dict()
    return ExitCode.OK, answer


class _Handler(BaseHTTPRequestHandler):
    server: "PlanServer"

    def log_message(self, format: str, *args: Any) -> None:  # noqa: A002 - http.server's name
        if self.server.log is not None:
            self.server.log(f"{self.address_string()} {format % args}")

    def _send(self, status: HTTPStatus, payload: dict[str, Any]) -> None:
        data = json.dumps(payload).encode()
        self.send_response(status)
        self.send_header("Content-Type", "application/json")
        self.send_header("Content-Length", str(len(data)))
        self.end_headers()
        self.wfile.write(data)

    def do_GET(self) -> None:  # noqa: N802 - http.server's name
        if self.path.rstrip("/") == "/health":
            self._send(HTTPStatus.OK, {"ok": True, "version": __version__, "served": self.server.served})
        else:
            self._send(HTTPStatus.NOT_FOUND, {"exit_code": int(ExitCode.USAGE), "message": f"no endpoint {self.path}; try POST /plan"})

    def do_POST(self) -> None:  # noqa: N802 - http.server's name
        if self.path.rstrip("/") != "/plan":
            self._send(HTTPStatus.NOT_FOUND, {"exit_code": int(ExitCode.USAGE), "message": f"no endpoint {self.path}; try POST /plan"})
            return
        t0 = time.perf_counter()
        try:
            length = int(self.headers.get("Content-Length", "0"))
            if length > MAX_REQUEST_BYTES:
                raise RequestError(f"request body of {length} bytes; at most {MAX_REQUEST_BYTES}")
            try:
                body = json.loads(self.rfile.read(length) or b"{}")
            except (json.JSONDecodeError, UnicodeDecodeError) as exc:
                raise RequestError(f"the body is not JSON ({exc})") from None
            if not isinstance(body, dict):
                raise RequestError("the body must be a JSON object")
            code, answer = plan_request(body)
        except RequestError as exc:
            code, answer = ExitCode.INVALID_INPUT, {"status": "bad_request", "message": str(exc)}
        except KpamError as exc:
            code, answer = ExitCode(exc.exit_code), {"status": "error", "message": _message(exc)}
        except Exception as exc:  # noqa: BLE001 - the service stays up whatever one request does
            code, answer = ExitCode.INTERNAL, {"status": "internal_error", "message": f"{type(exc).__name__}: {exc}"}
        self.server.served += 1
        self._send(STATUS[ExitCode(code)], {"exit_code": int(code), "seconds": round(time.perf_counter() - t0, 4), **answer})


class PlanServer(HTTPServer):
    """The single-threaded HTTP server of the service; ``served`` counts answered plan requests."""

    def __init__(self, port: int, host: str = "127.0.0.1", log=None):
        super().__init__((host, port), _Handler)
        self.served = 0
        self.log = log


def warm_up() -> list[str]:
    """Import what a plan with perception needs (onnxruntime, the planner) and load every
    category's exported networks found, before the first request; the categories loaded."""
    import kpamctl.perception.perceive  # noqa: F401
    import kpamctl.plan.planner  # noqa: F401
    import kpamctl.plan.timing  # noqa: F401
    from kpamctl.category import CATEGORIES
    from kpamctl.perception.runtime import load_session
    from kpamctl.perception.weights import KINDS, onnx_path

    loaded = []
    for name in CATEGORIES:
        if all(onnx_path(None, name, kind).is_file() for kind in KINDS):
            for kind in KINDS:
                load_session(None, name, kind)
            loaded.append(name)
    return loaded
