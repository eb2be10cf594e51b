"""TorchRL's ``Logger`` interface over an MCAP run log (:class:`lrprl.runs.mcap_log.McapWriter`), for
the training loop; apart from :mod:`lrprl.runs.mcap_log` so that reading a log needs no torch."""

from __future__ import annotations

import json
import os
from collections import defaultdict

from torchrl.record.loggers import Logger

from lrprl.runs.mcap_log import McapWriter, _plain


class MCAPLogger(Logger):
    """A TorchRL ``Logger`` writing to :class:`McapWriter`.

    ``log_metrics({"train/loss_actor": .., "train/alpha": ..}, step)`` writes one message per topic
    (``/train``) with ``frame = step``; ``log_scalar`` writes a one-field message; ``log_hparams``
    writes the config as one ``/hparams`` message. Videos and histograms are not MCAP messages
    here: ``log_video`` and ``log_histogram`` raise (``lrprl-video`` writes a run's video).
    """

    def __init__(self, writer: McapWriter, exp_name: str = "run"):
        self._writer = writer
        super().__init__(exp_name=exp_name, log_dir=os.path.dirname(writer.path))

    def _create_experiment(self):
        return self._writer

    def log_scalar(self, name: str, value: float, step: int | None = None) -> None:
        topic, _, key = name.rpartition("/")
        self._writer.log("/" + (topic or "scalars"), {"frame": step, key: float(value)})

    def log_metrics(self, metrics, step=None, *, keys_sep="/"):
        by_topic: dict[str, dict] = defaultdict(dict)
        for name, value in dict(metrics).items():
            topic, _, key = name.rpartition(keys_sep)
            by_topic[topic or "scalars"][key] = _plain(value)
        for topic, values in by_topic.items():
            self._writer.log("/" + topic, {"frame": step, **values})
        return metrics

    def log_hparams(self, cfg) -> None:
        from omegaconf import DictConfig, OmegaConf

        if isinstance(cfg, DictConfig):
            cfg = OmegaConf.to_container(cfg, resolve=True, enum_to_str=True)
        self._writer.log("/hparams", {"hparams": json.loads(json.dumps(dict(cfg), default=str))})

    def log_video(self, name: str, video, step: int | None = None, **kwargs) -> None:
        raise NotImplementedError(
            f"MCAPLogger does not store videos ({name}): lrprl-video renders a run's episode to MP4/GIF"
        )

    def log_histogram(self, name: str, data, **kwargs) -> None:
        raise NotImplementedError(
            f"MCAPLogger does not store histograms ({name}): log summary scalars instead"
        )

    def __repr__(self) -> str:
        return f"MCAPLogger({self._writer.path})"
