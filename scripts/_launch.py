"""What the launchers in scripts/ share: they run an installed command's module by the
path tests and old notes use (python puts scripts/ first on sys.path, so this is found)."""
import importlib
import sys


def run(module: str) -> None:
    try:
        main = importlib.import_module(module).main
    except ModuleNotFoundError as exc:
        if not (exc.name or '').startswith('mlmpc'):
            raise
        print(f'{module} is not installed: run scripts/setup.sh and source scripts/env.sh '
              f'({exc})', file=sys.stderr)
        sys.exit(2)
    sys.exit(main())
