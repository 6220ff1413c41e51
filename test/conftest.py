"""Shared test set-up: every test (and every module's shared fixtures) on its own ROS domain, localhost only."""
import gc
import itertools
import os

import pytest

# Before any rclpy import: isolate this run's DDS traffic from other runs.
os.environ.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 100))
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("RCUTILS_LOGGING_BUFFERED_STREAM", "1")

# Tests get domains 110-229 (FastDDS's ports allow up to 232); flip_sweep's
# workers use 0-101, so a sweep test's workers never meet another test's nodes.
# RHEX_TEST_DOMAINS=LO-HI narrows the range, e.g. for two test runs side by side.
_lo, _hi = (int(x) for x in os.environ.get("RHEX_TEST_DOMAINS", "110-229").split("-"))
TEST_DOMAINS = range(_lo, _hi + 1)
_next = itertools.count(os.getpid())


def _own_domain():
    """Set ROS_DOMAIN_ID to the next test domain for what runs until the generator resumes.

    rcl reads ROS_DOMAIN_ID at each context init. A context's DDS participant
    lives until its last node is destroyed, which for a node left to the
    garbage collector can be well into later tests; its transient-local
    writers (an action's status) then still answer their subscriptions. On
    its own domain nothing a test leaves behind reaches the next one; the
    collection afterwards frees what it left.
    """
    old = os.environ["ROS_DOMAIN_ID"]
    os.environ["ROS_DOMAIN_ID"] = str(TEST_DOMAINS[next(_next) % len(TEST_DOMAINS)])
    yield int(os.environ["ROS_DOMAIN_ID"])
    os.environ["ROS_DOMAIN_ID"] = old
    gc.collect()


@pytest.fixture(scope="module", autouse=True)
def module_ros_domain():
    """The domain of a module's shared (module-scoped) fixtures, e.g. a trial its tests read."""
    yield from _own_domain()


@pytest.fixture(autouse=True)
def own_ros_domain(module_ros_domain):
    """The domain of one test's contexts and node processes."""
    yield from _own_domain()
