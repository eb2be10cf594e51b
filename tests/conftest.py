import os
import sys

os.environ.setdefault("OMP_NUM_THREADS", "1")
# the robot of a user's own (tests/robots/lrprl_test_robots.py), importable here and in the
# lrprl-* processes the tests start, as a user's package would be
ROBOTS_DIR = os.path.join(os.path.dirname(os.path.abspath(__file__)), "robots")
sys.path.insert(0, ROBOTS_DIR)
os.environ["PYTHONPATH"] = os.pathsep.join(p for p in (ROBOTS_DIR, os.environ.get("PYTHONPATH")) if p)
os.environ.setdefault(
    "MUJOCO_GL", "egl"
)  # headless rendering (lrprl.explain.render), before MuJoCo is imported
os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])

import pytest  # noqa: E402
import torch  # noqa: E402

torch.set_num_threads(1)


@pytest.fixture(autouse=True)
def _seed():
    torch.manual_seed(0)


def pytest_collection_modifyitems(config, items):
    """``slow`` is every test not marked ``fast`` (``make test-slow``, ``-m slow``); the slow ones
    run first (in their order), so that on ``-n`` workers the many short ones fill in at the end
    rather than a long one running alone there (xdist hands tests out in this order)."""
    for item in items:
        if item.get_closest_marker("fast") is None:
            item.add_marker(pytest.mark.slow)
    items.sort(key=lambda item: item.get_closest_marker("fast") is not None)
