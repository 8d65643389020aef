#!/usr/bin/env python3
"""`mlmpc-estimate` (mlmpc_cli.estimate) by its old path."""
from _launch import run

run('mlmpc_cli.estimate')
