"""The case studies that ship with mlmpc_core, registered like any other plug-in through
the `mlmpc.case_studies` entry points of its setup.py."""
