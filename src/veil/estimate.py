"""Estimation of medium parameters from images (SPEC §4 application 2)."""

from __future__ import annotations
