"""Shared helpers: compose the real Hydra config the way lrprl-train does; run the apps."""

import atexit
import contextlib
import importlib
import multiprocessing
import multiprocessing.process
import os
import signal
import subprocess
import sys
import tempfile
import threading
from importlib.metadata import entry_points

from hydra import compose, initialize_config_dir

from lrprl.apps.train import CONF_DIR
from lrprl.envs import ROBOTS as REGISTRY

CRAWLER = "lrprl_test_robots:Crawler-v0"  # a robot of the user's own, by gymnasium id (tests/robots/)
ROBOTS = [*REGISTRY, CRAWLER]  # every robot of the registry, and the user's

TINY = [
    "budget=smoke",
    "net.gn_hidden=[16,8]",
    "net.mlp_hidden=[32,32]",
    "sac.batch_size=32",
    "sac.buffer_size=5000",
    "sac.utd=0.25",  # a quarter update per frame: the tests check bookkeeping, not learning
    "progress=false",
    "device=cpu",
    "torch_threads=1",
]


def assert_png_shows(path, draw, what: str = ""):
    """The app's PNG at ``path`` is, pixel for pixel, the figure ``draw(p)`` writes to ``p`` from
    the numbers the test read back from the app's own files (so the image shows those numbers:
    the figure functions' artists are checked against their data in tests/test_figures.py)."""
    import imageio.v3 as iio
    import numpy as np

    with tempfile.TemporaryDirectory() as d:
        again = os.path.join(d, "again.png")
        draw(again)
        shown, expected = iio.imread(path), iio.imread(again)
    assert shown.shape == expected.shape and np.array_equal(shown, expected), f"{path} does not show {what}"
    assert len(np.unique(shown.reshape(-1, shown.shape[-1]), axis=0)) > 16, f"{path} is nearly blank"


def no_renderer(why: str):
    """Skip a render test where this machine cannot draw a frame — fail instead where rendering
    is required (``LRPRL_RENDER=required``: CI, whose ``make test`` installs a headless GL)."""
    import pytest

    if os.environ.get("LRPRL_RENDER") == "required":
        pytest.fail(f"rendering is required here (LRPRL_RENDER=required): {why}", pytrace=False)
    pytest.skip(why)


def config(*overrides):
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        return compose("train", overrides=[*TINY, *overrides])


BIN = os.path.dirname(sys.executable)

# A warm interpreter that has imported the apps, torch, TorchRL and the envs once (multiprocessing's
# forkserver); each app below is a process forked from it: ~5 s of imports fewer per launch.
_FORKS = multiprocessing.get_context("forkserver")
_FORKS.set_forkserver_preload(
    ["lrprl.apps.train", "lrprl.apps.explain", "lrprl.apps.faithfulness", "lrprl.apps.report",
     "lrprl.apps.video", "lrprl.sac", "lrprl.explain.relevance", "lrprl.explain.faithfulness", "lrprl.envs.factory",
     "gymnasium_robotics", "hydra_plugins.hydra_joblib_launcher.joblib_launcher"]
)  # fmt: skip
_STARTED: list = []


def _app_process(entry: str, argv: list[str], cwd: str, env: dict, out: str, err: str) -> None:
    """In the forked process: what the interpreter does for a console script — ``PYTHONPATH`` on
    ``sys.path``, ``sys.exit(main())``, the threads' and ``atexit``'s exit handlers — with stdout and stderr in files."""
    for fd, path in ((1, out), (2, err)):
        os.dup2(os.open(path, os.O_WRONLY | os.O_CREAT | os.O_APPEND), fd)
    me = multiprocessing.current_process()  # a main process, as a fresh interpreter's
    me.name, me._identity, multiprocessing.process._parent_process = "MainProcess", (), None
    os.chdir(cwd)
    os.environ.clear()
    os.environ.update(env)
    sys.path[:0] = [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p]
    sys.argv = argv
    module, _, name = entry.partition(":")
    try:
        sys.exit(getattr(importlib.import_module(module), name)())
    finally:  # the interpreter's exit: join the threads (their exit hooks: loky's, futures'), atexit
        threading._shutdown()
        atexit._run_exitfuncs()


class App:
    """An ``lrprl-*`` app run as its console script runs it — its entry point, ``sys.argv``, cwd,
    environment, exit status, stdout and stderr, signals — in a process forked from the warm
    interpreter above, with the interface of :class:`subprocess.Popen` the tests use. The tests of
    what only a fresh interpreter shows (checks before the heavy imports, ``MKL_CBWR``, the wheel)
    start the real scripts (``subprocess``)."""

    def __init__(self, app: str, *args, cwd=None, env=None, stderr_to_stdout: bool = True):
        (entry,) = entry_points(group="console_scripts", name=app)
        self.args = [os.path.join(BIN, app), *map(str, args)]
        self._dir = tempfile.mkdtemp(prefix=f"{app}-")
        self._out = os.path.join(self._dir, "stdout")
        self._err = self._out if stderr_to_stdout else os.path.join(self._dir, "stderr")
        where = os.fspath(cwd or os.getcwd())
        environ = dict(os.environ if env is None else env)
        self._proc = _FORKS.Process(
            target=_app_process, args=(entry.value, self.args, where, environ, self._out, self._err)
        )
        self._proc.start()
        _STARTED.append(self._proc)
        self.pid, self.returncode = self._proc.pid, None

    def poll(self):
        if self._proc.exitcode is not None:
            self.returncode = self._proc.exitcode
        return self.returncode

    def wait(self, timeout=None) -> int:
        self._proc.join(timeout)
        if self.poll() is None:
            raise subprocess.TimeoutExpired(self.args, timeout)
        return self.returncode

    def communicate(self, timeout=None):
        self.wait(timeout)
        return self.stdout, (None if self._err == self._out else self.stderr)

    @property
    def stdout(self) -> str:
        return _read(self._out)

    @property
    def stderr(self) -> str:
        return _read(self._err)

    def send_signal(self, sig) -> None:
        """As :meth:`subprocess.Popen.send_signal`: nothing once the app has ended."""
        if self.poll() is None:
            with contextlib.suppress(ProcessLookupError):  # (ended since)
                os.kill(self.pid, sig)

    def kill(self) -> None:
        self.send_signal(signal.SIGKILL)


def _read(path) -> str:
    with open(path, errors="replace") as f:
        return f.read()


@atexit.register
def _kill_leftovers():  # (before multiprocessing's own exit joins them: a failed test's app)
    for proc in _STARTED:
        if proc.exitcode is None:
            proc.kill()


def run_app(app: str, *args, timeout=300, **kwargs) -> App:
    """:class:`App` run to its end, stdout and stderr apart (as ``subprocess.run(capture_output=True)``)."""
    proc = App(app, *args, stderr_to_stdout=False, **kwargs)
    try:
        proc.wait(timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        raise
    return proc


def train_cli(run_dir, *overrides):
    """``lrprl-train`` in ``run_dir`` (an :class:`App`: stdout and stderr together)."""
    return App("lrprl-train", *TINY, *overrides, f"hydra.run.dir={run_dir}")


def train_run(cfg, run_dir, on_eval=()):
    """One run trained by what ``lrprl-train`` calls (:func:`lrprl.sac.train_job`): its result."""
    from lrprl.sac import train_job

    (result,) = train_job(cfg, run_dir, on_eval_of=lambda config: list(on_eval)).values()
    return result


def sequential_rollouts(env, actor, episodes: int, max_steps: int = 10**7):
    """The oracle of :func:`lrprl.lrp.algorithm.rollout_states`: ``episodes`` deterministic
    episodes of ``actor`` (in its own dtype) one after another in ``env``, TorchRL's
    ``env.rollout`` each, concatenated."""
    import torch
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    from lrprl.lrp.algorithm import InDtype

    dtype = next(actor.parameters()).dtype
    policy = actor if dtype == env.action_spec.dtype else InDtype(actor, env.action_spec.dtype)
    with set_exploration_type(ExplorationType.DETERMINISTIC), torch.no_grad():
        runs = [env.rollout(max_steps, policy, break_when_any_done=True) for _ in range(episodes)]
    return torch.cat(runs, 0)
