"""mlmpc-users: the operator screen's users file (salted scrypt hashes, mode 0600).

    mlmpc-users add NAME --role operator --file FILE

The password is asked twice without echo (getpass), or read as one line from stdin
with --password-stdin (scripts); it is never printed or passed on the command line."""
from __future__ import annotations

import argparse
import getpass
import sys


def main(argv=None) -> int:
    from mlmpc_hmi.users import ROLES, UsersError, add_user
    ap = argparse.ArgumentParser(prog='mlmpc-users', description=__doc__.split('\n\n')[0])
    sub = ap.add_subparsers(dest='action', required=True)
    add = sub.add_parser('add', help='add a user, or replace its role and password')
    add.add_argument('name')
    add.add_argument('--role', required=True, choices=ROLES)
    add.add_argument('--file', required=True, help='the users file (created 0600)')
    add.add_argument('--password-stdin', action='store_true',
                     help='read the password as one line from stdin')
    args = ap.parse_args(argv)
    if args.password_stdin:
        password = sys.stdin.readline().rstrip('\n')
    else:
        password = getpass.getpass(f'password for {args.name}: ')
        if getpass.getpass('again: ') != password:
            print('mlmpc-users: the passwords differ', file=sys.stderr)
            return 1
    try:
        add_user(args.file, args.name, args.role, password)
    except UsersError as exc:
        print(f'mlmpc-users: {exc}', file=sys.stderr)
        return 1
    print(f'{args.name} ({args.role}) -> {args.file}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
