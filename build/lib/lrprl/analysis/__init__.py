"""Collecting runs, statistics and figures."""
