#!/usr/bin/env python3
"""Point the ROS wheels' exported CMake targets at this interpreter's include dirs.

The wheels were built on a machine whose Python lived under /opt/python/cp311-cp311;
their `export_*__rosidl_generator_pyExport.cmake` files name that machine's Python and
numpy include directories, and CMake's generate step refuses targets whose include
paths do not exist. Rewriting them in the venv's copies needs no root. Idempotent:
prints how many files it changed (0 on a second run).
"""
import re
import sys
import sysconfig
from pathlib import Path

import numpy

BUILD_PY = re.compile(r'/opt/python/cp3\d+-cp3\d+/include/python3\.\d+')
BUILD_NUMPY = re.compile(r'/opt/python/cp3\d+-cp3\d+/lib/python3\.\d+/site-packages/numpy/_core/include')


def main() -> int:
    prefix = Path(sys.prefix)
    py_include = sysconfig.get_paths()['include']
    np_include = numpy.get_include()
    for needed in (py_include, np_include):
        if not Path(needed, 'Python.h' if needed == py_include else 'numpy').exists():
            print(f'fix_wheel_cmake: missing include directory {needed} '
                  '(install the Python development headers)', file=sys.stderr)
            return 1
    changed = 0
    for path in sorted(prefix.glob('share/*/cmake/export_*__rosidl_generator_pyExport.cmake')):
        text = path.read_text()
        fixed = BUILD_NUMPY.sub(np_include, BUILD_PY.sub(py_include, text))
        if fixed != text:
            path.write_text(fixed)
            changed += 1
    print(f'fix_wheel_cmake: {changed} file(s) rewritten under {prefix}/share')
    return 0


if __name__ == '__main__':
    sys.exit(main())
