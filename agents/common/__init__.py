"""Shared by every other agents package: seed ranges, command-line options and atomic file writes."""
