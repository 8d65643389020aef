#!/usr/bin/env python3
"""`mlmpc-replay` (mlmpc_cli.replay) by its old path."""
from _launch import run

run('mlmpc_cli.replay')
