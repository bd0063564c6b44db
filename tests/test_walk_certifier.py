"""The walk's background certifier (casplan.humanoid.certifier): a forked worker that gives the
certificates the walking process would, even when the world changes or the worker dies."""

from __future__ import annotations

import pytest

from casplan.check import trajectory_is_safe
from casplan.humanoid.certifier import BackgroundCertifier, background_available

from .test_certify_motion import box_on_the_path, hand_sideways

pytestmark = pytest.mark.skipif(not background_available(),
                                reason="needs two cores and the fork start method")


@pytest.fixture
def arm(pr2_model):
    """A PR2 torso + right-arm problem and a two-waypoint motion of the hand sideways."""
    return hand_sideways(pr2_model)


def test_the_worker_certifies_as_this_process_does(arm):
    problem, X = arm
    certifier = BackgroundCertifier({"arm": problem})
    certifier.submit("arm", X)
    certifier.submit("arm", X[::-1])
    assert certifier.pending() == 2 and certifier.worker is not None
    first, second = certifier.take(), certifier.take()
    assert first.report == trajectory_is_safe(X, problem)
    assert second.report == trajectory_is_safe(X[::-1], problem)
    assert first.report.safe and first.seconds > 0.0 and certifier.pending() == 0
    certifier.close()
    assert certifier.worker is None


def test_a_world_changed_after_the_fork_gets_a_fresh_worker(arm):
    """An obstacle added after the worker forked is certified against: no stale world."""
    problem, X = arm
    certifier = BackgroundCertifier({"arm": problem})
    certifier.submit("arm", X)
    before = certifier.worker
    problem.collision.add_obstacle(box_on_the_path(problem, X))
    certifier.submit("arm", X)
    assert certifier.worker is not before
    assert certifier.take().report.safe  # submitted before the box: certified without it
    report = certifier.take().report
    assert not report.safe and report.first_collision["other"] == "box"
    certifier.close()


def test_a_dead_worker_loses_no_certificate(arm):
    """Jobs the worker cannot answer are certified here when taken."""
    problem, X = arm
    certifier = BackgroundCertifier({"arm": problem})
    certifier.submit("arm", X)
    assert certifier.take().report.safe  # the worker is up
    problem.collision.add_obstacle(box_on_the_path(problem, X))
    certifier.submit("arm", X)
    worker = certifier.worker
    assert worker is not None
    worker.kill()
    worker.join()
    report = certifier.take().report
    assert report == trajectory_is_safe(X, problem) and not report.safe
    certifier.submit("arm", X[:1])  # a new worker starts
    assert certifier.take().report.safe
    certifier.close()
