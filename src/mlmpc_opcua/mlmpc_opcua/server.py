"""mlmpc-plant-server: the simulated plant of a case study behind an OPC UA server, as a
DCS runs it: started on its own, before a campaign, and up after one ends.

    mlmpc-plant-server --config FILE --units N --endpoint opc.tcp://HOST:4840/mlmpc/ \
        --certs SITE_DIR --users SECRETS_FILE [--timing lockstep|realtime] \
        [--unit-config N=FILE ...]

Only Basic256Sha256 and Aes256_Sha256_RsaPss with SignAndEncrypt are offered;
--insecure-loopback binds 127.0.0.1 only and offers security None (debugging). Each unit
owns its ISA-88 phase state; its phase methods are added where a layout gives none."""
from __future__ import annotations

import argparse
import asyncio
import logging
import signal
import sys
from pathlib import Path
from urllib.parse import urlparse

from asyncua import Server, ua

from mlmpc_core.config import ConfigError, load_config
from mlmpc_core.plants import io_sizes, make_plant
from mlmpc_opcua.address_space import UnitIO, add_phase_methods, project_layout
from mlmpc_opcua.certs import SERVER_URI
from mlmpc_opcua.history import TagHistory
from mlmpc_opcua.security import POLICIES, RequestService, SiteRuleset, SiteUsers, \
    validator
from mlmpc_opcua.stepping import UnitStepper
from mlmpc_opcua.tags import HISTORIZED, NAMESPACE_URI, PHASE_METHODS
from mlmpc_opcua.unit_runtime import UnitRuntime

log = logging.getLogger('mlmpc_opcua.server')


def parser(prog='mlmpc-plant-server') -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog=prog, description=__doc__.split('\n')[0])
    ap.add_argument('--config', required=True, help='campaign config (the plant of each unit)')
    ap.add_argument('--set', action='append', default=[], metavar='KEY=VALUE')
    ap.add_argument('--units', type=int, default=1)
    ap.add_argument('--unit-config', action='append', default=[], metavar='N=FILE',
                    help="unit N's plant from FILE (and the --set values) instead of "
                         '--config: a site whose units differ (the same case study)')
    ap.add_argument('--endpoint', default='opc.tcp://0.0.0.0:4840/mlmpc/')
    ap.add_argument('--certs', type=Path, help='site folder of mlmpc-opcua-certs')
    ap.add_argument('--users', type=Path, help='secrets file of mlmpc-opcua-users (0600)')
    ap.add_argument('--insecure-loopback', action='store_true',
                    help='127.0.0.1 only, security None, no login: for debugging')
    ap.add_argument('--timing', choices=('lockstep', 'realtime'), default='lockstep')
    ap.add_argument('--rate-factor', type=float, default=1.0,
                    help='realtime: sim seconds per wall second')
    ap.add_argument('--input-timeout-s', type=float, default=5.0,
                    help='lockstep: wall seconds to wait for an MV_Request')
    ap.add_argument('--held-sample-s', type=float, default=0.5,
                    help='lockstep: wall seconds per sample while an operator holds a unit '
                         '(the process keeps evolving)')
    ap.add_argument('--safe-input', default='hold')
    ap.add_argument('--namespace', default=NAMESPACE_URI)
    return ap


def unit_io(cfg, timing: str) -> UnitIO:
    ny, nu = io_sizes(cfg)
    nx = len(make_plant(cfg).start_batch(1).x)  # a throwaway plant: the state's size
    y_label, u_label = cfg.case_study.labels
    return UnitIO(ny, nx, nu, y_label, u_label, (float(cfg.mpc.u_min), float(cfg.mpc.u_max)),
                  timing)


def unit_configs(args, io: UnitIO) -> dict:
    """unit index -> its own config (--unit-config); ValueError names a bad one."""
    own = {}
    for item in args.unit_config:
        index, sep, path = item.partition('=')
        if not sep or not index.isdigit() or not 1 <= int(index) <= args.units:
            raise ValueError(f'--unit-config {item!r}: want N=FILE, N from 1 to {args.units}')
        cfg = load_config(path, args.set)
        if unit_io(cfg, args.timing) != io:
            raise ValueError(f'--unit-config {item!r}: not the I/O of --config (another '
                             'case study or input bounds)')
        own[int(index)] = cfg
    return own


async def build(args, layout=project_layout) -> tuple[Server, list[UnitRuntime]]:
    """The server with its units, not started. layout: how a unit's tags are laid out."""
    cfg = load_config(args.config, args.set)
    io = unit_io(cfg, args.timing)
    own = unit_configs(args, io)
    endpoint = args.endpoint
    if args.insecure_loopback:
        endpoint = urlparse(endpoint)._replace(
            netloc=f'127.0.0.1:{urlparse(endpoint).port or 4840}').geturl()
    elif not (args.certs and args.users):
        raise ValueError('--certs and --users are needed (or --insecure-loopback)')
    users = SiteUsers(args.users) if args.users else None
    server = Server(user_manager=users)
    await server.init()
    server.set_endpoint(endpoint)
    server.set_server_name('mlmpc plant server')
    await server.set_application_uri(SERVER_URI)
    server.set_force_server_timestamp(False)
    ns = await server.register_namespace(args.namespace)
    history = TagHistory()
    history.attach(server)
    runtimes, tag_of, requests = [], {}, {}
    for unit in range(1, args.units + 1):
        tags = await layout(server, ns, unit, io)
        if not any(name in tags for name in PHASE_METHODS):
            tags.update(await add_phase_methods(tags['Unit']))
        stepper = UnitStepper(own.get(unit, cfg), args.safe_input)
        rt = UnitRuntime(server, stepper, tags, args.timing, args.rate_factor,
                         args.input_timeout_s, args.held_sample_s, history)
        runtimes.append(rt)
        tag_of.update({node.nodeid: tag for tag, node in tags.items()})
        requests[tags['MV_Request'].nodeid] = rt
        # by count (the running and the last batch), not by age: lockstep sample times
        # are on a clock of their own
        await history.historize([tags[t] for t in HISTORIZED], count=2 * (stepper.K + 1) + 8)
        await rt.stamp_initial_values(HISTORIZED)
    server.iserver.attribute_service = RequestService(server.iserver.aspace, requests)
    if args.insecure_loopback:
        server.set_security_policy([ua.SecurityPolicyType.NoSecurity])
        if users is None:
            server.set_identity_tokens([ua.AnonymousIdentityToken])
    else:
        server.set_security_policy(POLICIES, permission_ruleset=SiteRuleset(users, tag_of))
        server.set_identity_tokens([ua.UserNameIdentityToken])
        await server.load_certificate(str(args.certs / 'server' / 'server.pem'))
        await server.load_private_key(str(args.certs / 'server' / 'server.key.pem'))
        server.set_certificate_validator(await validator(args.certs / 'trusted', 'client'))
    return server, runtimes


async def serve(args, layout=project_layout) -> int:
    server, runtimes = await build(args, layout)
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        loop.add_signal_handler(sig, stop.set)
    async with server:
        print(f'mlmpc plant server: {len(runtimes)} unit(s) on {args.endpoint} '
              f'({args.timing})', flush=True)
        await stop.wait()
        for rt in runtimes:
            await rt.abort('the plant server stopped')
    return 0


def main(argv=None, layout=project_layout) -> int:
    args = parser().parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format='%(levelname)s %(name)s: %(message)s')
    try:
        return asyncio.run(serve(args, layout))
    except (ConfigError, ValueError, OSError) as exc:
        print(f'mlmpc-plant-server: {exc}', file=sys.stderr)
        return 2


if __name__ == '__main__':
    sys.exit(main())
