#!/usr/bin/env python3
"""`mlmpc-campaign` (mlmpc_cli.campaign) by its old path."""
from _launch import run

run('mlmpc_cli.campaign')
