"""The test suite (a regular package, so that worker processes import its modules from here and
not the top-level ``tests`` package that commonroad-crime 0.4.0 installs into site-packages)."""
