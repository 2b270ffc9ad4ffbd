"""The robot tests: real-time loops against emulated robots on loopback (robot_helpers.py is importable from
every folder below this one)."""
