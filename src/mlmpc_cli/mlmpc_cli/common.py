"""What the commands share: the campaign command as a child process, and the source
checkout (configs, tests, git) for the benchmarks that measure a checkout."""
from __future__ import annotations

import importlib.util
import os
import sys
from pathlib import Path

# mlmpc-campaign in this interpreter: a child campaign as a user runs it, PATH or not
CAMPAIGN = (sys.executable, '-m', 'mlmpc_cli.campaign')


def checkout() -> Path:
    """The source checkout: MLMPC_ROOT, which scripts/env.sh sets."""
    root = os.environ.get('MLMPC_ROOT')
    if not root:
        sys.exit('MLMPC_ROOT is not set: source scripts/env.sh of the checkout to measure')
    return Path(root)


def test_module(relpath: str, name: str):
    """A module of the checkout's tests/ (the fault harness, the paper's claims), loaded
    from its file: test code is not installed, and only these benchmarks reuse it."""
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, checkout() / 'tests' / relpath)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # dataclasses look their module up there
    spec.loader.exec_module(module)
    return module
