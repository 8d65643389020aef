"""Test-session wiring: core on sys.path, one ROS domain id per run, localhost discovery."""
import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
# The core is plain Python: importable without a colcon build.
sys.path.insert(0, str(ROOT / 'src' / 'mlmpc_core'))


_domain_ctx = None


def pytest_configure(config):
    """Reserve a ROS_DOMAIN_ID for this run before anything creates an rclpy context.

    Every node process a test starts inherits it, and ROS_AUTOMATIC_DISCOVERY_RANGE
    keeps discovery on this host, so parallel runs and other sessions never cross-talk.
    """
    global _domain_ctx
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    try:
        from domain_coordinator import domain_id
    except ImportError:  # core-only runs without the ROS venv
        return
    _domain_ctx = domain_id()
    os.environ['ROS_DOMAIN_ID'] = str(_domain_ctx.__enter__())


def pytest_unconfigure(config):
    if _domain_ctx is not None:
        _domain_ctx.__exit__(None, None, None)
