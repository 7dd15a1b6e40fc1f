"""Gymnasium environments; registered by ``import bfr_gym`` and built with ``gymnasium.make``."""
