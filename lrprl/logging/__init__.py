"""MCAP run logs: writer, TorchRL logger, tolerant reader."""

from lrprl.logging.mcap_log import LogContents, MCAPLogger, McapWriter, read_log, write_log

__all__ = ["LogContents", "MCAPLogger", "McapWriter", "read_log", "write_log"]
