"""The collision rows' Jacobians against finite differences, in every mode of the term.

Modes: discrete or swept (continuous) × with or without self pairs × swept in pieces
(``max_sweep_step``). Each row is d_safe − d of one contact; a row is compared only where the
same pair fills it at x and at x ± h (a contact that enters or leaves a slot is a different
function).

Two collision models:

- the **sphere model** (``panda_spherized.urdf``): every distance is in closed form (sphere–sphere,
  sphere–capsule for the swept spheres), and TrajOpt's α is the exact barycentric weight of the
  contact on the capsule's axis, so every row is exact — the tolerance is round-off;
- the **hull model** (convex hulls through FCL/libccd, whose distances carry ~1e-7 m of noise):
  discrete rows are exact up to that noise; swept rows are exact where the contact's support is
  at one pose (α ∈ {0, 1}), which these cases set up; elsewhere the α-blend is an
  approximation of the hull's barycentric weight and is not held to FD.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import casplan
from casplan import data
from casplan.blocks import EvalOptions
from casplan.collision.linearization import UNUSED, CollisionBlock, _pair_key

PANDA = data.robot_urdf("panda")
SPHERES = data.robot_urdf("panda", "_spherized")
ARM = "+".join(f"panda_joint{i}" for i in range(1, 8))
READY = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
FOLDED = np.array([0.3, 0.9, 0.2, -2.9, 2.6, 0.4, -0.6])
"""A posture that brings the hand near the upper arm (self pairs within the query distance)."""


@pytest.fixture(scope="module")
def panda() -> casplan.Robot:
    return casplan.Robot.load(PANDA)


def _spec(obstacles: list[dict], *, continuous: bool, self_collision: bool, spheres: bool,
          sweep_step: float = math.inf, n_steps: int = 3, start_fixed: bool = False,
          dist_pen: float = 0.03) -> dict:
    params: dict = {"coeffs": [10], "dist_pen": [dist_pen], "continuous": continuous,
                    "self_collision": self_collision, "max_contacts": 4, "query_distance": 0.2}
    if math.isfinite(sweep_step):
        params["max_sweep_step"] = sweep_step
    robot: dict = {"urdf": str(PANDA), "start": READY.tolist()}
    if spheres:
        robot["collision_urdf"] = str(SPHERES)
    return {"robot": robot, "scene": {"obstacles": obstacles},
            "basic_info": {"n_steps": n_steps, "manip": ARM, "start_fixed": start_fixed},
            "costs": [{"type": "collision", "params": params}],
            "init_info": {"type": "stationary"}}


def _ball(name: str, xyz, radius: float = 0.05) -> dict:
    return {"name": name, "type": "sphere", "radius": radius,
            "pose": {"xyz": [float(v) for v in xyz]}}


def _block(problem: casplan.Problem) -> CollisionBlock:
    (block,) = [b for b in problem.blocks if isinstance(b, CollisionBlock)]
    return block


def _row_keys(block: CollisionBlock) -> list:
    """The pair (and piece) filling each row at the last evaluation, None for unused slots."""
    keys: list = []
    for slots, found in zip(block.slots, block.last_contacts, strict=True):
        keys += [_pair_key(c) for c in found] + [None] * (slots.count - len(found))
    return keys


def _dense(block: CollisionBlock, jac: np.ndarray, n: int) -> np.ndarray:
    J = np.zeros((block.n_rows, n))
    np.add.at(J, (block.jac_rows, block.jac_cols), jac)
    return J


def check_gradients(problem: casplan.Problem, X: np.ndarray, h: float, atol: float,
                    rows: np.ndarray | None = None) -> int:
    """Compare every stable row's Jacobian with central differences; returns rows × vars checked.

    The swept pieces are counted on X itself for all evaluations (a solve's reference)."""
    block = _block(problem)
    x = X.reshape(-1)
    options = EvalOptions(sweep_reference=X)
    values, jac = block.evaluate(x, options)
    keys = _row_keys(block)
    J = _dense(block, jac, x.size)
    chosen = range(block.n_rows) if rows is None else rows
    checked = 0
    for i in range(x.size):
        e = np.zeros_like(x)
        e[i] = h
        plus, _ = block.evaluate(x + e, options)
        keys_plus = _row_keys(block)
        minus, _ = block.evaluate(x - e, options)
        keys_minus = _row_keys(block)
        for r in chosen:
            if keys[r] is None or not keys[r] == keys_plus[r] == keys_minus[r]:
                continue
            fd = (plus[r] - minus[r]) / (2 * h)
            assert J[r, i] == pytest.approx(fd, abs=atol), (r, i, keys[r], values[r])
            checked += 1
    return checked


def _near(robot: casplan.Robot, q: np.ndarray, link: str, offset) -> np.ndarray:
    T = robot.kinematics(ARM).link_transform_numeric(link, q)
    return T[:3, 3] + np.asarray(offset, float)


# --------------------------------------------------------------------------- discrete


@pytest.mark.parametrize("spheres", [True, False], ids=["spheres", "hulls"])
@pytest.mark.parametrize("self_collision", [False, True], ids=["obstacles", "with_self"])
def test_discrete_rows_are_exact(panda, spheres, self_collision):
    X = np.array([READY, FOLDED, FOLDED + 0.05])
    obstacles = [_ball("a", _near(panda, FOLDED, "panda_hand", (0.0, 0.09, 0.02))),
                 _ball("b", _near(panda, READY, "panda_link5", (0.08, 0.0, 0.0)))]
    problem = casplan.compile(_spec(obstacles, continuous=False, self_collision=self_collision,
                                    spheres=spheres), panda)
    h, atol = (1e-6, 1e-7) if spheres else (1e-4, 2e-3)
    assert check_gradients(problem, X, h, atol) > 40


def test_self_rows_move_both_links(panda):
    """A self pair's row has ∂r/∂q = nᵀ(J_a(p_a) − J_b(p_b)): both links' Jacobians, with signs
    (the sphere model, where every such row is exact, sees it)."""
    problem = casplan.compile(_spec([], continuous=False, self_collision=True, spheres=True),
                              panda)
    X = np.array([FOLDED, FOLDED + 0.02, FOLDED - 0.03])
    block = _block(problem)
    block.evaluate(X.reshape(-1), EvalOptions(sweep_reference=X))
    self_rows = [r for r, k, s in zip(range(block.n_rows), _row_keys(block),
                                      [s for s in block.slots for _ in range(s.count)],
                                      strict=True) if k is not None and s.kind == "self"]
    assert len(self_rows) >= 3, "the folded posture should bring links near each other"
    assert check_gradients(problem, X, 1e-6, 1e-7, np.array(self_rows)) > 3 * 7


# --------------------------------------------------------------------------- swept


def _swept_case(panda, spheres: bool, sweep_step: float = math.inf) -> tuple:
    """Three waypoints moving the hand past a ball: segment 0 approaches it, segment 1 leaves."""
    q1 = READY + np.array([0.2, 0.25, 0.1, 0.3, -0.2, 0.1, 0.2])
    X = np.array([READY, q1, q1 + np.array([0.5, -0.3, 0.2, 0.25, 0.3, -0.2, 0.1])])
    ball = _ball("ball", _near(panda, q1, "panda_hand", (0.0, 0.0, -0.12)), 0.04)
    problem = casplan.compile(_spec([ball], continuous=True, self_collision=False,
                                    spheres=spheres, sweep_step=sweep_step), panda)
    return problem, X


def test_swept_sphere_rows_are_exact_for_every_alpha(panda):
    """Swept spheres are capsules: α is the exact barycentric weight, every row exact."""
    problem, X = _swept_case(panda, spheres=True)
    block = _block(problem)
    block.evaluate(X.reshape(-1), EvalOptions(sweep_reference=X))
    alphas = [c.contact.alpha for found in block.last_contacts for c in found]
    assert any(0.05 < a < 0.95 for a in alphas), alphas  # interior α are exercised
    assert any(a in (0.0, 1.0) for a in alphas) or len(alphas) > 3
    assert check_gradients(problem, X, 1e-6, 1e-6) > 50


def test_swept_hull_rows_are_exact_where_one_pose_supports(panda):
    """With hulls, rows whose contact is supported at one pose (α ∈ {0, 1}) are exact: the
    gradient lands on that waypoint alone (swapping α and 1 − α would put it on the other)."""
    problem, X = _swept_case(panda, spheres=False)
    block = _block(problem)
    block.evaluate(X.reshape(-1), EvalOptions(sweep_reference=X))
    rows, r = [], 0
    for slots, found in zip(block.slots, block.last_contacts, strict=True):
        rows += [r + k for k, c in enumerate(found) if c.contact.alpha in (0.0, 1.0)]
        r += slots.count
    assert len(rows) >= 2
    assert check_gradients(problem, X, 1e-4, 2e-3, np.array(rows)) > 2 * 7


def test_swept_pieces_are_exact_and_counted_on_the_reference(panda):
    """Subdivided sweeps: each piece's gradient goes to both waypoints by the piece's
    fractions; with the pieces counted on a fixed reference the rows have no jumps."""
    problem, X = _swept_case(panda, spheres=True, sweep_step=0.1)
    block = _block(problem)
    block.evaluate(X.reshape(-1), EvalOptions(sweep_reference=X))
    assert max(c.j for found in block.last_contacts for c in found) >= 1  # several pieces
    assert check_gradients(problem, X, 1e-6, 1e-6) > 50


def test_piece_count_does_not_jump_inside_a_perturbation(panda):
    """A joint step just past a multiple of max_sweep_step: counted on the point evaluated, the
    piece count changes inside ±1e-3 and the rows jump; counted on the solve's reference they
    move by no more than their slope allows."""
    step = 0.1
    q1 = READY.copy()
    q1[0] += 3 * step + 2e-4
    X = np.array([READY, q1, q1])
    ball = _ball("ball", _near(panda, READY + (q1 - READY) * 0.5, "panda_hand", (0, 0, -0.1)))
    problem = casplan.compile(_spec([ball], continuous=True, self_collision=False, spheres=True,
                                    sweep_step=step), panda)
    block = _block(problem)
    x = X.reshape(-1)
    e = np.zeros_like(x)
    e[7] = -1e-3  # q1[0] − 1e-3: three pieces instead of four when counted on the point
    fixed = EvalOptions(sweep_reference=X)
    _, jac = block.evaluate(x, fixed)
    slope = float(np.abs(_dense(block, jac, x.size)[:, 7]).max())
    a, _ = block.evaluate(x, fixed)
    b, _ = block.evaluate(x + e, fixed)
    assert np.abs(a - b).max() <= 2 * slope * 1e-3 + 1e-9
    block.evaluate(x + e, EvalOptions())  # counted on the point itself: 3 pieces
    assert len(np.unique([p.j for found in block.last_contacts for p in found])) <= 3


# --------------------------------------------------------------------------- fixed endpoints


def test_margin_is_clipped_to_a_fixed_endpoints_clearance(panda):
    """A fixed start 1 cm from an obstacle with a 3 cm margin: the segment leaving it cannot be
    clearer than the start itself, so its row is clipped to the start's clearance (0, not the
    2 cm that would drive the penalty up for nothing)."""
    hand = _near(panda, READY, "panda_hand", (0.0, 0.0, 0.0))
    T = panda.kinematics(ARM).link_transform_numeric("panda_hand", READY)
    probe = casplan.compile(_spec([_ball("probe", hand + T[:3, 2] * 0.3, 0.01)],
                                  continuous=False, self_collision=False, spheres=True), panda)
    # a ball 1 cm from the moving sphere nearest the probe
    nearest = min(probe.collision.contacts_at(READY, 2.0, self_collision=False),
                  key=lambda c: c.distance)
    centre = nearest.point_a + nearest.normal * (0.01 + 0.03)
    spec = _spec([_ball("near", centre, 0.03)], continuous=True, self_collision=False,
                 spheres=True, start_fixed=True, dist_pen=0.03)
    problem = casplan.compile(spec, panda)
    away = READY + np.array([0, -0.3, 0, 0.3, 0, 0, 0])
    X = np.array([READY, away, away])
    values, _ = _block(problem).evaluate(X.reshape(-1), EvalOptions(sweep_reference=X))
    first = _block(problem).slots[0]
    row = values[first.first_row : first.first_row + first.count]
    used = row[row > UNUSED]
    assert used.size >= 1
    assert used.max() == pytest.approx(0.0, abs=1e-6)  # clipped: d_start − d_swept = 0



# --------------------------------------------------------------------------- swept self pairs


def _self_swept_case(panda, spheres: bool, sweep_step: float = math.inf) -> tuple:
    """The folded posture and two neighbours: the hand sweeps past the upper arm and base."""
    spec = _spec([], continuous=True, self_collision=True, spheres=spheres,
                 sweep_step=sweep_step)
    spec["costs"][0]["params"]["self_continuous"] = True
    problem = casplan.compile(spec, panda)
    X = np.array([FOLDED, FOLDED + 0.1, FOLDED - 0.15])
    return problem, X


def _self_rows(block: CollisionBlock, keep=lambda c: True) -> np.ndarray:
    rows, r = [], 0
    for slots, found in zip(block.slots, block.last_contacts, strict=True):
        if slots.kind == "self_swept":
            rows += [r + k for k, c in enumerate(found) if keep(c)]
        r += slots.count
    return np.array(rows, dtype=int)


def test_swept_self_sphere_rows_are_exact(panda):
    """Swept self pairs of the sphere model (a sphere's motion relative to the other link is a
    capsule there): every row nᵀ(J_a(p) − J_b(p)), split by α, is exact, α interior or not."""
    problem, X = _self_swept_case(panda, spheres=True)
    block = _block(problem)
    assert {s.kind for s in block.slots} == {"swept", "self_swept"}  # no discrete self rows
    block.evaluate(X.reshape(-1), EvalOptions(sweep_reference=X))
    rows = _self_rows(block)
    alphas = [c.contact.alpha for s, found in zip(block.slots, block.last_contacts, strict=True)
              if s.kind == "self_swept" for c in found]
    assert len(rows) >= 6 and any(0.05 < a < 0.95 for a in alphas)
    assert check_gradients(problem, X, 1e-6, 1e-6, rows) > 6 * 7


def test_swept_self_hull_rows_are_exact_where_one_pose_supports(panda):
    problem, X = _self_swept_case(panda, spheres=False)
    block = _block(problem)
    block.evaluate(X.reshape(-1), EvalOptions(sweep_reference=X))
    rows = _self_rows(block, lambda c: c.contact.alpha in (0.0, 1.0))
    assert len(rows) >= 3
    assert check_gradients(problem, X, 1e-4, 2e-3, rows) > 3 * 7


def test_swept_self_pieces_are_exact(panda):
    problem, X = _self_swept_case(panda, spheres=True, sweep_step=0.05)
    block = _block(problem)
    block.evaluate(X.reshape(-1), EvalOptions(sweep_reference=X))
    assert max(c.j for s, found in zip(block.slots, block.last_contacts, strict=True)
               if s.kind == "self_swept" for c in found) >= 1
    assert check_gradients(problem, X, 1e-6, 1e-6, _self_rows(block)) > 6 * 7


def test_self_sweeps_default_on_when_the_start_is_near_itself(panda):
    """The folded start has links within 5 cm of each other: self pairs are swept by default;
    with self_continuous: false they are checked at the waypoints."""
    spec = _spec([], continuous=True, self_collision=True, spheres=False)
    spec["robot"]["start"] = FOLDED.tolist()
    kinds = {s.kind for s in _block(casplan.compile(spec, panda)).slots}
    assert "self_swept" in kinds and "self" not in kinds
    spec["costs"][0]["params"]["self_continuous"] = False
    kinds = {s.kind for s in _block(casplan.compile(spec, panda)).slots}
    assert "self" in kinds and "self_swept" not in kinds


# --------------------------------------------------------------------------- arcs


def test_arc_pieces_split_a_turning_segment_and_stay_exact(panda):
    """A 1.2 rad turn of joint 1 (and smaller ones of three others) moves the hand along an arc
    far off its chord: the sagitta rule splits the segment (counted on the reference) and the
    pieces' rows — their margins widened by each piece's sagitta — are exact. (A turn of joint
    1 alone would tie the box corners above and below each other, where the sagitta, a
    maximum over corners, has no derivative.)"""
    q1 = READY + np.array([1.2, 0.2, 0, 0.3, 0, 0.2, 0])
    X = np.array([READY, q1, q1])
    ball = _ball("ball", _near(panda, READY + (q1 - READY) * 0.5, "panda_hand", (0, 0, -0.12)))
    spec = _spec([ball], continuous=True, self_collision=False, spheres=True)
    spec["costs"][0]["params"]["max_sweep_deviation"] = 0.005
    spec["costs"][0]["params"]["sagitta_margin"] = True
    problem = casplan.compile(spec, panda)
    block = _block(problem)
    pieces = block.arc_pieces(X, [(0, 1), (1, 2)])
    assert pieces is not None and pieces[0] >= 3 and pieces[1] == 1
    block.evaluate(X.reshape(-1), EvalOptions(sweep_reference=X))
    assert max(c.j for found in block.last_contacts for c in found) >= 1
    assert check_gradients(problem, X, 1e-6, 1e-6) > 20


def test_the_sagitta_widens_the_margin_of_swept_rows(panda):
    """The same turn with sagitta_margin off and on: every swept row's value grows by its
    link's sagitta on its piece (millimetres here), never shrinks."""
    q1 = READY + np.array([1.2, 0.2, 0, 0.3, 0, 0.2, 0])
    X = np.array([READY, q1, q1])
    ball = _ball("ball", _near(panda, READY + (q1 - READY) * 0.5, "panda_hand", (0, 0, -0.12)))
    values = []
    for on in (False, True):
        spec = _spec([ball], continuous=True, self_collision=False, spheres=True)
        spec["costs"][0]["params"]["sagitta_margin"] = on
        block = _block(casplan.compile(spec, panda))
        values.append(block.evaluate(X.reshape(-1), EvalOptions(sweep_reference=X))[0])
    used = values[0] > UNUSED
    extra = values[1][used] - values[0][used]
    assert used.sum() >= 2 and extra.min() >= 0.0 and 0.001 < extra.max() < 0.1


def test_a_stationary_trajectory_queries_the_world_once_per_configuration(panda, monkeypatch):
    """Waypoints at one configuration reuse its contacts: the rows and Jacobian equal those of
    waypoints computed one by one (a step off by 1e-13 rad is a configuration of its own)."""
    obstacles = [_ball("a", _near(panda, FOLDED, "panda_hand", (0.0, 0.09, 0.02)))]
    problem = casplan.compile(_spec(obstacles, continuous=False, self_collision=True,
                                    spheres=False, n_steps=4), panda)
    block = _block(problem)
    calls = []
    contacts = block.world.contacts
    monkeypatch.setattr(block.world, "contacts", lambda *a, **k: calls.append(1) or
                        contacts(*a, **k))
    same = np.tile(FOLDED, (4, 1))
    values, jac = block.evaluate(same.reshape(-1))
    per_kind = len(calls)
    assert per_kind == len({s.kind for s in block.slots if s.step == 0})
    apart = same.copy()
    apart[1:] += np.array([1e-13, 2e-13, 3e-13])[:, None]  # the same postures, other bytes
    calls.clear()
    values_apart, jac_apart = block.evaluate(apart.reshape(-1))
    assert len(calls) == 4 * per_kind
    np.testing.assert_allclose(values, values_apart, atol=1e-9)
    np.testing.assert_allclose(jac, jac_apart, atol=1e-9)
    assert np.any(values != UNUSED)


def test_problems_of_one_group_share_their_link_jacobians():
    """Two problems of a robot's group share its link Jacobians; another size or link list
    gets its own, and they give the poses a fresh build gives."""
    from casplan.collision.kinematics import LinkJacobians, link_jacobians

    robot = casplan.Robot.load("panda")
    spec = {"basic_info": {"n_steps": 6, "manip": "arm"},
            "costs": [{"type": "collision", "params": {"coeffs": [10], "dist_pen": [0.02]}}],
            "init_info": {"type": "stationary"}}
    first, second = casplan.compile(spec, robot), casplan.compile(spec, robot)
    assert first.collision.jacobians is second.collision.jacobians
    kin = first.kinematics
    links = first.collision.moving_links()
    assert link_jacobians(kin, links, 3).n_steps == 3
    assert link_jacobians(kin, links[:2], 6).links == links[:2]
    X = np.random.default_rng(0).uniform(-1, 1, (6, kin.n_dof))
    p = kin.parameter_values()
    T, dT = first.collision.jacobians.evaluate(X, p)
    T0, dT0 = LinkJacobians(kin, links, 6).evaluate(X, p)
    np.testing.assert_array_equal(T, T0)
    np.testing.assert_array_equal(dT, dT0)


def test_problems_of_one_group_share_their_certificate_fk():
    """The certificates of two problems of a robot's group share one FK of their links, and it
    gives the poses and derivatives a fresh one gives."""
    from casplan.certify.fk import BatchFK, batch_fk
    from casplan.check import certificate_parts

    robot = casplan.Robot.load("panda")
    spec = {"basic_info": {"n_steps": 6, "manip": "arm"},
            "costs": [{"type": "collision", "params": {"coeffs": [10], "dist_pen": [0.02]}}],
            "init_info": {"type": "stationary"}}
    first, second = casplan.compile(spec, robot), casplan.compile(spec, robot)
    (_, fk), (_, fk2) = certificate_parts(first), certificate_parts(second)
    assert fk is not None and fk is fk2
    kin, links = first.kinematics, first.collision.moving_links()
    assert batch_fk(kin, links[:2]).n_links == 2  # another link list: its own
    Q = np.random.default_rng(1).uniform(-1, 1, (20, kin.n_dof))
    p = kin.parameter_values()
    fresh = BatchFK(kin, links)(Q, p)
    for _ in range(2):  # and again: nothing of a call stays in the next
        for got, want in zip(fk(Q, p), fresh, strict=True):
            np.testing.assert_array_equal(got, want)


def test_link_jacobians_keep_their_most_recent_sizes(monkeypatch):
    """A shared LinkJacobians keeps MAPS_KEPT mapped calls, dropping the least recently used:
    a size asked for again stays, the oldest other one goes, and answers do not change."""
    import casplan.collision.kinematics as K

    monkeypatch.setattr(K, "MAPS_KEPT", 3)
    kin = casplan.Robot.load("panda").kinematics("arm")
    jac = K.LinkJacobians(kin, ["panda_link7"], 4)
    p = kin.parameter_values()
    X = np.random.default_rng(2).uniform(-1, 1, (6, kin.n_dof))
    first = jac.poses_many(X[:1], p)
    for n in (2, 3, 1, 4):  # 1 asked for again before 4 comes in
        jac.poses_many(X[:n], p)
    assert list(jac._pose_maps) == [3, 1, 4]
    np.testing.assert_array_equal(jac.poses_many(X[:1], p), first)
    for n in (2, 5, 6, 2):
        jac.evaluate_many(X[:n], p)
    assert list(jac._jac_maps) == [5, 6, 2]


ALWAYS_NEAR = [["panda_link5", "panda_link7"], ["panda_link5", "panda_hand"]]
"""The Panda's link pairs whose bounds meet in every posture (the forearm's end and the
wrist): allowed, so that some postures have no self pair near."""


def test_waypoints_whose_self_pairs_are_all_far_skip_their_self_query(panda, monkeypatch):
    """Self rows of waypoints no self pair can reach (the bounds at every waypoint at once):
    their query is skipped, and the rows, their Jacobian, the contacts and the world's link
    poses afterwards are those of querying every waypoint."""
    obstacles = [_ball("a", _near(panda, FOLDED, "panda_hand", (0.0, 0.09, 0.02)))]
    spec = _spec(obstacles, continuous=False, self_collision=True, spheres=False, n_steps=5)
    del spec["costs"][0]["params"]["query_distance"]  # the self query: 3 cm past the margin
    spec["robot"]["allow_collisions"] = ALWAYS_NEAR  # else every posture has a pair near
    block = _block(casplan.compile(spec, panda))
    X = np.array([READY, READY + 0.1, FOLDED, FOLDED + 0.02, READY - 0.1])
    calls = []
    contacts = block.world.contacts
    monkeypatch.setattr(block.world, "contacts", lambda *a, **k: calls.append(k) or
                        contacts(*a, **k))

    def run() -> tuple:
        values, jac = block.evaluate(X.reshape(-1))
        poses = {k: v.copy() for k, v in block.world.link_poses.items()}
        return values, jac, [list(map(_pair_key, c)) for c in block.last_contacts], poses

    skipped = run()
    self_queries = sum(1 for k in calls if k.get("self_collision"))
    calls.clear()
    monkeypatch.setattr(block, "_self_near", lambda T: None)
    every = run()
    assert self_queries < sum(1 for k in calls if k.get("self_collision")) == 5
    assert self_queries >= 2  # the folded waypoints were queried
    np.testing.assert_array_equal(skipped[0], every[0])
    np.testing.assert_array_equal(skipped[1], every[1])
    assert skipped[2] == every[2]
    assert skipped[3].keys() == every[3].keys()
    for link, T in every[3].items():
        np.testing.assert_array_equal(skipped[3][link], T)
    assert any(c for s, c in zip(block.slots, block.last_contacts, strict=True)
               if s.kind == "self")  # the folded arm's own pairs are rows


def test_self_pairs_near_bound_the_self_contacts_at_every_pose(panda):
    """:meth:`CollisionWorld.self_pairs_near` at many poses at once is True exactly where the
    pruning of a self query at that pose keeps a pair — so False only where it finds none."""
    acm = casplan.collision.AllowedCollisionMatrix(panda, extra=ALWAYS_NEAR)
    world = casplan.collision.CollisionWorld(panda, acm=acm)
    world.set_link_poses({"panda_link0": np.eye(4)})
    kin = panda.kinematics(ARM)
    links = kin.moving_links()
    rng = np.random.default_rng(6)
    Q = np.vstack([READY + rng.normal(size=(6, 7)) * 0.2, FOLDED + rng.normal(size=(6, 7)) * 0.2])
    poses = np.array([[kin.link_transform_numeric(k, q) for k in links] for q in Q])
    for margin in (0.0, 0.02, 0.05):
        near = world.self_pairs_near(poses, links, margin)
        kept = []
        for stack in poses:
            world.set_link_poses(dict(zip(links, stack, strict=True)))
            kept.append(world._self.near(margin, None, False).size > 0)
            if not near[len(kept) - 1]:
                assert not world.contacts(margin, obstacles=False)
        assert near.tolist() == kept
    assert 0 < near.sum() < len(Q)  # some poses have pairs near, some none
