#!/usr/bin/env python3
"""Write requirements.lock from the project venv: every distribution pip installed.

`pip freeze` would also list the metadata the ROS wheels embed for their bundled
packages (rclpy, std_msgs, ...), which are not installable by those names; only
distributions whose INSTALLER is pip are pinned.
"""
import importlib.metadata as md
import sys
from pathlib import Path

SKIP = {'pip', 'setuptools'}


def main() -> int:
    pins = sorted({f"{d.metadata['Name']}=={d.version}" for d in md.distributions()
                   if (d.read_text('INSTALLER') or '').strip() == 'pip'
                   and d.metadata['Name'].lower() not in SKIP}, key=str.lower)
    out = Path(__file__).resolve().parent.parent / 'requirements.lock'
    out.write_text('# Pinned full set: the pip-installed distributions of a venv built from '
                   'requirements.in.\n# Regenerate with scripts/lock_requirements.py after '
                   'changing requirements.in.\n' + '\n'.join(pins) + '\n')
    print(f'{len(pins)} pins -> {out}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
