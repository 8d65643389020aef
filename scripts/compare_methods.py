#!/usr/bin/env python3
"""`mlmpc-compare-methods` (mlmpc_cli.compare_methods) by its old path."""
from _launch import run

run('mlmpc_cli.compare_methods')
