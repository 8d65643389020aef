"""Make a campaign key: one per campaign, given to every host with --key-file.

    mlmpc-campaign-key new /etc/mlmpc/campaign.key

The file is 256 random bits, hex, mode 0600; the campaign id every host derives from it
is printed. An existing file is never overwritten.
"""
import argparse
import sys
from pathlib import Path

from mlmpc_bringup.run_folder import RunFolderError, provisioned_id
from mlmpc_ros.auth import create_key_file


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    sub = ap.add_subparsers(dest='command', required=True)
    sub.add_parser('new', help='make a key file').add_argument('file')
    sub.add_parser('id', help="the campaign id of a key file").add_argument('file')
    args = ap.parse_args(argv)
    path = Path(args.file)
    if args.command == 'new':
        if path.exists():
            print(f'error: {path} exists; a key is never overwritten', file=sys.stderr)
            return 2
        create_key_file(path)
    try:
        print(f'campaign {provisioned_id(path)}: key {path.resolve()}')
    except RunFolderError as exc:  # `id` of a file that is not a usable key
        print(f'error: {exc}', file=sys.stderr)
        return 2
    return 0


if __name__ == '__main__':
    sys.exit(main())
