"""Test-collection rules shared by the whole suite."""

import importlib.util

# veil.torch and its doctests need the optional torch extra; without it they are not collected
# (tests/veil_torch skips on its own).
collect_ignore = [] if importlib.util.find_spec("torch") else ["src/veil/torch"]
