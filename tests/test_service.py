"""kpamctl serve: plan requests over HTTP/JSON on a loopback port — good ones answered with the
trajectory, bad ones with the command line's exit class and message — and the service keeps
running after a failed request."""

from __future__ import annotations

import json
import threading
import urllib.error
import urllib.request

import pytest

from kpamctl.object_model import save_object_json
from kpamctl.service import PlanServer
from tests.conftest import REPO
from tests.test_planner import mug_object

SPEC = REPO / "specs" / "mug_in_box.yaml"


@pytest.fixture(scope="module")
def server():
    srv = PlanServer(0)  # any free loopback port
    thread = threading.Thread(target=srv.serve_forever, daemon=True)
    thread.start()
    yield f"http://127.0.0.1:{srv.server_address[1]}"
    srv.shutdown()
    srv.server_close()


def _post(url: str, body) -> tuple[int, dict]:
    data = body if isinstance(body, bytes) else json.dumps(body).encode()
    req = urllib.request.Request(url + "/plan", data=data, headers={"Content-Type": "application/json"})
    try:
        with urllib.request.urlopen(req, timeout=120) as r:
            return r.status, json.loads(r.read())
    except urllib.error.HTTPError as e:
        return e.code, json.loads(e.read())


@pytest.fixture(scope="module")
def mug_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("serve") / "mug.json"
    save_object_json(mug_object(), path)
    return path


def test_health(server):
    with urllib.request.urlopen(server + "/health", timeout=10) as r:
        data = json.loads(r.read())
    assert data["ok"] is True and "version" in data


def test_a_good_request_is_answered_with_the_trajectory_and_a_file(server, mug_file, tmp_path):
    status, ans = _post(server, {"spec": str(SPEC), "object": str(mug_file), "output": str(tmp_path / "t.json")})
    assert status == 200 and ans["exit_code"] == 0 and ans["status"] == "success", ans.get("message")
    assert ans["trajectory"]["joint_names"][0] == "iiwa_joint_1" and len(ans["trajectory"]["knots"]) > 10
    assert json.loads((tmp_path / "t.json").read_text())["knots"] == ans["trajectory"]["knots"]


def test_bad_requests_get_the_exit_classes_and_the_service_stays_up(server, mug_file, tmp_path):
    status, ans = _post(server, b"not json")
    assert status == 400 and ans["exit_code"] == 3 and "not JSON" in ans["message"]
    status, ans = _post(server, {"spec": str(SPEC)})
    assert status == 400 and "'rgbd'" in ans["message"]
    broken = SPEC.read_text().replace("type: point_to_point", "type: point_to_pont", 1)
    status, ans = _post(server, {"spec_text": broken, "object": str(mug_file)})
    assert status == 400 and ans["exit_code"] == 3 and "did you mean 'point_to_point'" in ans["message"]
    small = SPEC.read_text().replace("inner: [0.24, 0.24, 0.10]", "inner: [0.05, 0.05, 0.10]")
    status, ans = _post(server, {"spec_text": small, "object": str(mug_file)})
    assert status == 422 and ans["exit_code"] == 4 and ans["check"] == "container"
    status, ans = _post(server, {"spec": str(tmp_path / "missing.yaml"), "object": str(mug_file)})
    assert status == 400 and "missing.yaml" in ans["message"]
    status, ans = _post(server, {"spec": str(SPEC), "object": str(mug_file)})  # still serving
    assert status == 200 and ans["exit_code"] == 0
