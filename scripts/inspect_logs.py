#!/usr/bin/env python3
"""`mlmpc-inspect-logs` (mlmpc_cli.inspect_logs) by its old path."""
from _launch import run

run('mlmpc_cli.inspect_logs')
