"""lrprl-inspect on real run logs, complete and truncated."""

import csv
import json
import os
import shutil
import subprocess
import sys

import pytest
from helpers import config, train_run

from lrprl.runs.mcap_log import McapWriter, read_log

INSPECT = os.path.join(os.path.dirname(sys.executable), "lrprl-inspect")


def run(*args):
    return subprocess.run([INSPECT, *map(str, args)], capture_output=True, text=True)


@pytest.fixture(scope="module")
def run_log(tmp_path_factory):
    d = tmp_path_factory.mktemp("run")
    train_run(config("env=fetch_reach", "net=mlp"), d)
    return d / "run.mcap"


def test_summary_topics_and_csv(run_log, tmp_path):
    out = run(run_log)
    assert out.returncode == 0 and "complete" in out.stdout
    for topic in ("/train", "/eval", "/episode", "/perf"):
        assert topic in out.stdout
    evals = read_log(run_log).topic("/eval")
    assert f"return={evals[-1]['return']:.4g}" in out.stdout  # the last value of each metric
    lines = run(run_log, "--topic", "/eval").stdout.splitlines()
    assert [json.loads(line)["frame"] for line in lines] == [e["frame"] for e in evals]
    run(run_log, "--csv", tmp_path / "eval.csv", "--topic", "/eval")
    rows = list(csv.DictReader(open(tmp_path / "eval.csv")))
    assert [float(r["return"]) for r in rows] == pytest.approx([e["return"] for e in evals])
    assert json.loads(run(run_log, "--config").stdout)["env"]["name"] == "fetch_reach"
    bad = run(run_log, "--topic", "/nope")
    assert bad.returncode == 2 and "/eval" in bad.stderr


def test_a_truncated_log_is_reported_and_recovered(run_log, tmp_path):
    # a writer killed mid-run: flushed chunks on disk, no footer
    writer = McapWriter(tmp_path / "killed.mcap", {"config": {"json": "{}"}})
    for i in range(300):
        writer.log("/train", {"frame": i, "loss": float(i)})
    writer.flush()
    writer.log("/train", {"frame": 300, "loss": 0.0})  # still buffered when "killed"
    shutil.copy(tmp_path / "killed.mcap", tmp_path / "cut.mcap")
    writer.close()
    data = (tmp_path / "cut.mcap").read_bytes()
    (tmp_path / "cut.mcap").write_bytes(data[: len(data) - 5])  # and a torn last record
    out = run(tmp_path / "cut.mcap")
    assert out.returncode == 1 and "TRUNCATED" in out.stdout and "problem" in out.stdout
    rec = run(tmp_path / "cut.mcap", "--recover", tmp_path / "fixed.mcap")
    assert rec.returncode == 0
    fixed = read_log(tmp_path / "fixed.mcap")
    assert fixed.complete and fixed.metadata["config"] == {"json": "{}"}
    frames = [m["frame"] for m in fixed.topic("/train")]
    assert frames == list(range(len(frames))) and len(frames) >= 1
    # a real run log cut in half keeps its first chunks
    data = run_log.read_bytes()
    (tmp_path / "half.mcap").write_bytes(data[: len(data) // 2])
    half = read_log(tmp_path / "half.mcap")
    assert not half.complete and half.error


@pytest.mark.fast
def test_the_torchrl_logger_writes_hparams_and_refuses_what_it_cannot_store(tmp_path):
    import torch

    from lrprl.runs.mcap_logger import MCAPLogger

    with McapWriter(tmp_path / "log.mcap", {}) as writer:
        logger = MCAPLogger(writer)
        logger.log_hparams({"sac": {"alpha_init": 0.05}, "seed": 3})
        logger.log_metrics({"train/loss": torch.tensor(1.5)}, step=7)
        with pytest.raises(NotImplementedError, match="lrprl-video"):
            logger.log_video("eval/video", torch.zeros(1, 2, 3, 4, 4))
        with pytest.raises(NotImplementedError, match="histograms"):
            logger.log_histogram("weights", [1.0, 2.0])
    log = read_log(tmp_path / "log.mcap")
    assert log.topic("/hparams") == [{"hparams": {"sac": {"alpha_init": 0.05}, "seed": 3}}]
    assert log.topic("/train") == [{"frame": 7, "loss": 1.5}]


def test_reading_logs_and_reporting_need_no_torch():
    """lrprl-inspect and lrprl-report start in well under a second: nothing they import pulls in
    torch or torchrl (~5 s of imports; the training loop's TorchRL logger lives apart)."""
    code = (
        "import sys, lrprl.runs.mcap_log, lrprl.apps.inspect, lrprl.analysis.report, lrprl.analysis.collect;"
        "print(sorted(m for m in ('torch', 'torchrl', 'tensordict') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
