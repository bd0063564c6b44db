"""The browser viewer: scene contents, panels, interactive mode, the CLI, and a real browser.

Tests that need viser or Chromium are skipped without them; CI installs both (``.ci/run``).
"""

from __future__ import annotations

import importlib.util
import json
import signal
import socket
import subprocess
import sys
import threading
import time
import urllib.request
import warnings

import numpy as np
import pytest

import casplan
from casplan.errors import CasplanError
from casplan.viewer import commands
from casplan.viewer.contacts import GREEN, RED, contact_color
from casplan.viewer.panels import costs_markdown, progress_data
from casplan.viewer.screenshot import content_fraction, decode_png, find_chromium
from casplan.viewer.server import free_port
from casplan.viewer.trajectory import end_effector, targets

from .conftest import JOINT_START, ROOT, SPECS, default_sigint

TABLE_SPEC = str(SPECS / "pr2_arm_to_joint_target_table.yaml")
needs_viser = pytest.mark.skipif(importlib.util.find_spec("viser") is None,
                                 reason="viser is not installed (casplan[viewer])")
needs_chromium = pytest.mark.skipif(find_chromium() is None, reason="no Chromium")


def _compile(spec):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return casplan.compile(spec)


@pytest.fixture(scope="module")
def table():
    """The tutorial's joint target with the table: (problem, result); 2 accepted SQP steps."""
    problem = _compile(TABLE_SPEC)
    return problem, casplan.solve(problem)


@pytest.fixture
def result_file(table, tmp_path):
    """The table result written as a file (without a spec entry)."""
    path = tmp_path / "table.json"
    table[1].to_json(path)
    return path


def _wait(predicate, timeout: float = 20.0) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError("timed out waiting")
        time.sleep(0.02)


# ----------------------------------------------------------------------------- pure parts


def test_contact_colour_is_red_inside_and_green_beyond_the_margin():
    assert (contact_color(-0.01, 0.025) == RED).all() and (contact_color(0.0, 0.025) == RED).all()
    assert (contact_color(0.03, 0.025) == GREEN).all()
    halfway = contact_color(0.0125, 0.025)
    assert halfway[1] > RED[1] and halfway[0] > 200  # towards yellow


def test_costs_panel_names_every_term_and_marks_violations(table):
    _, result = table
    text = costs_markdown(result.costs, result.violations, 1e-4, result.status)
    assert all(name in text for name in [*result.costs, *result.violations])
    assert "✗" not in text and "✗" in costs_markdown({}, {"goal": 0.5}, 1e-4)


def test_progress_plot_has_one_point_per_accepted_step(table):
    _, result = table
    it, merit, log_viol = progress_data(result.log)
    assert it.tolist() == list(range(1, result.iterations + 1))
    assert np.all(log_viol >= -12) and merit[-1] <= merit[0]


def test_end_effector_and_targets():
    joint = _compile(str(SPECS / "pr2_arm_to_joint_target.yaml"))
    assert end_effector(joint) == "r_gripper_tool_frame"
    (target,) = targets(joint)  # the joint target, at the tool frame
    assert target.name == "joint" and target.T_world.shape == (4, 4)
    pose = _compile({
        "robot": {"model": "pr2", "start": JOINT_START},
        "basic_info": {"n_steps": 3, "manip": "rightarm"},
        "costs": [{"type": "joint_vel", "params": {"coeffs": [1]}}],
        "constraints": [{"type": "pose", "name": "goal", "params": {
            "xyz": [0.6, -0.2, 0.8], "wxyz": [1, 0, 0, 0], "link": "r_gripper_palm_link"}}],
        "init_info": {"type": "stationary"}})
    assert end_effector(pose) == "r_gripper_palm_link"
    assert np.allclose(targets(pose)[0].T_world[:3, 3], [0.6, -0.2, 0.8])


def test_content_fraction_tells_a_blank_picture():
    blank = np.full((40, 60, 3), 255, np.uint8)
    assert content_fraction(blank) == 0.0
    blank[10:30, 20:40] = (40, 90, 200)
    assert content_fraction(blank) == pytest.approx(400 / 2400)


# ----------------------------------------------------------------------------- bad input


def test_a_result_of_another_robot_is_refused(table, tmp_path):
    data = json.loads(table[1].to_json())
    data.update(robot="panda", dofs=[f"panda_joint{i}" for i in range(1, 8)])
    path = tmp_path / "panda.json"
    path.write_text(json.dumps(data))
    with pytest.raises(CasplanError, match=r"robot 'panda'.*spec plans 'pr2'"):
        commands.load(path, TABLE_SPEC, out=None)


def test_a_result_names_its_spec_or_asks_for_it(result_file):
    data = json.loads(result_file.read_text())
    assert data["spec_path"].endswith("pr2_arm_to_joint_target_table.yaml")
    data["spec_path"] = ""
    result_file.write_text(json.dumps(data))
    with pytest.raises(CasplanError, match="does not name its spec; give it with --spec"):
        commands.load(result_file, out=None)
    data["spec_path"] = TABLE_SPEC
    result_file.write_text(json.dumps(data))
    problem, result = commands.load(result_file, out=None)
    assert result.trajectory.shape == (problem.n_steps, problem.n_dof)


def test_a_missing_mesh_is_named_and_the_rest_is_shown(tmp_path):
    from casplan.viewer.meshes import MissingMeshWarning, link_visuals

    (tmp_path / "arm.urdf").write_text("""<robot name="arm">
      <link name="base"><visual><geometry><box size="0.1 0.1 0.1"/></geometry></visual></link>
      <link name="tip"><visual><geometry><mesh filename="meshes/nothere.stl"/></geometry>
      </visual></link>
      <joint name="j" type="revolute"><parent link="base"/><child link="tip"/>
        <axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
    </robot>""")
    robot = casplan.Robot.load(tmp_path / "arm.urdf")
    with pytest.warns(MissingMeshWarning, match="tip: meshes/nothere.stl"):
        visuals = link_visuals(robot)
    assert list(visuals) == ["base"]


def test_an_address_of_another_machine_is_a_clear_error():
    with pytest.raises(CasplanError, match=r"--host 192\.0\.2\.1: cannot serve on this address"):
        free_port("192.0.2.1", 8080)


@needs_viser
def test_a_busy_port_gives_the_next_free_one_and_says_so(capsys):
    from casplan.viewer.server import start_server

    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        server, url = start_server(port=port)
        try:
            assert server.get_port() != port and url.startswith("http://127.0.0.1:")
            assert f"port {port} is in use; using {server.get_port()}" in capsys.readouterr().out
        finally:
            server.stop()


# ----------------------------------------------------------------------------- the viewer


@pytest.fixture(scope="module")
def viewer(table):
    """A viewer of the table result, on a port the system picks."""
    problem, result = table
    shown = commands.view(result, problem, port=0, out=None)
    yield shown
    shown.close()


EXPECTED_NODES = ["/robot/base_link", "/robot/r_forearm_link", "/robot/r_gripper_palm_link",
                  "/robot/l_forearm_link", "/scene/table", "/targets/joint",
                  "/trajectory/ee_path", "/trajectory/waypoints",
                  "/trajectory/ghosts/r_forearm_link/visual_0"]


def _assert_scene_holds_the_problem(shown) -> None:
    names = set(shown.node_names())
    missing = [n for n in EXPECTED_NODES if n not in names]
    assert not missing, f"not in the served scene: {missing}"
    assert all(shown.server.scene.get_handle_by_name(n) is not None for n in EXPECTED_NODES)


@needs_viser
def test_viewer_scene_holds_robot_links_obstacles_and_trajectory(viewer):
    _assert_scene_holds_the_problem(viewer)
    ghost = viewer.server.scene.get_handle_by_name("/trajectory/ghosts/r_forearm_link/visual_0")
    assert len(ghost.batched_positions) == viewer.problem.n_steps


@needs_viser
def test_timeline_moves_the_robot_and_the_contacts(viewer):
    frame = viewer.server.scene.get_handle_by_name("/robot/r_gripper_palm_link")
    viewer.slider.value = 0
    start = np.array(frame.position)
    viewer.slider.value = viewer.problem.n_steps - 1
    assert viewer.step == viewer.problem.n_steps - 1
    assert np.linalg.norm(np.array(frame.position) - start) > 0.1
    closest = min(range(viewer.view.n_steps), key=lambda t: min(
        [c.distance for c in viewer.view.contacts[t]], default=np.inf))
    viewer.set_step(closest)
    assert viewer.view.contacts[closest], "the tutorial passes within the margin + 4 cm"
    assert viewer.view.contacts[closest][0].link in viewer.contacts_text.content
    assert viewer.server.scene.get_handle_by_name("/contacts/normals") is not None


@needs_viser
def test_play_advances_the_timeline(viewer):
    viewer.set_step(0)
    viewer.speed.value = 20.0
    viewer.play_button.value = True  # a click
    try:
        _wait(lambda: viewer.step >= 2, timeout=5)
    finally:
        viewer.play_button.value = True
    assert viewer.play_button.label == "Play"


@needs_viser
@needs_chromium
def test_browser_renders_the_scene(viewer, tmp_path):
    from casplan.viewer.screenshot import Chromium

    t0 = time.monotonic()
    with Chromium(960, 600) as browser:
        browser.open(viewer.url)
        _wait(lambda: len(viewer.server.get_clients()) > 0)
        png = browser.wait_for_scene(timeout=45)
    elapsed = time.monotonic() - t0
    (tmp_path / "scene.png").write_bytes(png)
    image = decode_png(png)
    assert image.shape == (600, 960, 3)
    assert content_fraction(image) > 0.05, "the picture is (nearly) blank"
    _assert_scene_holds_the_problem(viewer)
    assert elapsed < 60, f"the browser test took {elapsed:.1f} s"


# ----------------------------------------------------------------------------- interactive


def _solve_in_thread(problem, session) -> tuple[threading.Thread, dict]:
    """Start casplan.solve(problem, callback=session) in a thread; its result lands in out["r"]."""
    out: dict = {}
    solver = threading.Thread(
        target=lambda: out.setdefault("r", casplan.solve(problem, callback=session)))
    solver.start()
    return solver, out


@needs_viser
def test_interactive_step_then_continue_through_the_gui(table):
    from casplan.viewer import interactive_callback

    problem, _ = table
    session = interactive_callback(problem, port=0, out=None)
    solver, out = _solve_in_thread(problem, session)
    try:
        _wait(lambda: session.paused)
        assert session.pauses == 1 and "paused" in session.status_text.content
        assert session.viewer.view is not None  # the first iterate is shown
        session.step_button.value = True  # Step: one more iteration, then pause again
        _wait(lambda: session.pauses == 2 and session.paused)
        session.continue_button.value = True  # Continue: to the end
        solver.join(timeout=30)
    finally:
        session.resume("hidden")
        solver.join(timeout=30)
        session.viewer.close()
    assert out["r"].converged and session.pauses == 2
    assert len(session.records) == out["r"].iterations


@needs_viser
@pytest.mark.parametrize("solver", ["sqp", "ipopt"])
def test_solve_interactive_pauses_end_by_timeout(table, solver):
    """The interactive mode wraps the solve as a callback, for either back end; a plain solve
    afterwards knows nothing of it."""
    from casplan.viewer.interactive import _SHARED, close_shared, solve_interactive

    problem, _ = table
    try:
        result = solve_interactive(problem, timeout=0.01, port=0, solver=solver)
        session = _SHARED["session"]
    finally:
        close_shared()
    assert result.converged and session.pauses >= 1
    if solver == "sqp":
        assert session.pauses == result.iterations
    assert casplan.solve(problem).converged and "session" not in _SHARED


@needs_viser
@needs_chromium
def test_closing_the_browser_never_stops_a_solve(table):
    from casplan.viewer import interactive_callback
    from casplan.viewer.screenshot import Chromium

    problem, _ = table
    session = interactive_callback(problem, port=0, out=None)
    solver, out = _solve_in_thread(problem, session)
    try:
        _wait(lambda: session.paused)
        with Chromium(640, 400) as browser:
            browser.open(session.url)
            _wait(lambda: len(session.viewer.server.get_clients()) > 0)
        solver.join(timeout=30)  # the last tab closed: the solve runs to the end by itself
        assert not solver.is_alive() and out["r"].converged
    finally:
        session.resume("hidden")
        solver.join(timeout=30)
        session.viewer.close()


# ----------------------------------------------------------------------------- the command


def _start(args: list[str]) -> tuple[subprocess.Popen, str, float]:
    t0 = time.monotonic()
    proc = subprocess.Popen([sys.executable, "-m", "casplan.cli", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, preexec_fn=default_sigint)
    for line in proc.stdout:
        if line.startswith("casplan viewer: "):
            return proc, line.split()[2], time.monotonic() - t0
    proc.wait(5)
    raise AssertionError(f"no URL said; stderr: {proc.stderr.read()}")


def _stop(proc: subprocess.Popen) -> int:
    proc.send_signal(signal.SIGINT)  # Ctrl-C
    return proc.wait(timeout=10)


@needs_viser
def test_casplan_view_serves_the_scene_quickly(result_file):
    proc, url, ready = _start(["view", str(result_file), "--spec", TABLE_SPEC, "--port", "0"])
    try:
        assert url.startswith("http://127.0.0.1:")
        with urllib.request.urlopen(url, timeout=10) as page:
            assert page.status == 200 and b"<html" in page.read(2000).lower()
    finally:
        assert _stop(proc) == 0
    print(f"casplan view ready after {ready:.2f} s")
    assert ready < 6.0  # the target is 2 s on an idle machine; CI runners share cores


@needs_viser
def test_casplan_solve_view_and_interactive(tmp_path):
    proc, url, _ = _start(["solve", TABLE_SPEC, "--view", "--port", "0"])
    assert _stop(proc) == 0 and url.startswith("http://127.0.0.1:")
    done = subprocess.run([sys.executable, "-m", "casplan.cli", "solve", TABLE_SPEC,
                           "--interactive", "--timeout", "0", "--port", "0"],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert "interactive solve: open http://127.0.0.1:" in done.stdout
    assert "converged" in done.stdout


def _readme_render_commands() -> list[list[str]]:
    """The README's ``casplan solve … --out table.json`` and ``casplan render …`` lines."""
    import shlex

    text = (ROOT / "README.md").read_text().replace("\\\n", " ")
    lines = [ln.split("#")[0].strip() for ln in text.splitlines()]
    wanted = [ln for ln in lines if ln.startswith("casplan render table.json")
              or (ln.startswith("casplan solve") and ln.endswith("--out table.json"))]
    assert len(wanted) == 2, wanted
    return [shlex.split(ln)[1:] for ln in wanted]


@needs_viser
@needs_chromium
def test_the_readme_render_command_writes_its_picture(tmp_path):
    """The README's own solve and render commands, as written (their files in tmp_path)."""
    from casplan.cli import main

    solve, render = _readme_render_commands()
    swap = {"table.json": str(tmp_path / "table.json"), "traj.png": str(tmp_path / "traj.png")}
    assert main([swap.get(a, a) for a in solve]) == 0
    assert main([swap.get(a, a) for a in render]) == 0
    image = decode_png((tmp_path / "traj.png").read_bytes())
    assert image.shape == (900, 1400, 3) and content_fraction(image) > 0.05


def test_importing_casplan_does_not_import_viser():
    code = "import sys, casplan; sys.exit('viser' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code], timeout=60).returncode == 0
