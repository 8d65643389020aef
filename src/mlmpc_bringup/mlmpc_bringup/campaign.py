"""Run a campaign through the node graph: plant, MPC and learner as three OS processes.

The launcher is a small rclpy node of its own that only listens to /learner/events for
progress and the end of the campaign; it never touches the control loop. Ctrl-C or a
crashed node ends every child by its PID; finished MCAP files stay readable because each
is renamed into place only once complete.
"""
from __future__ import annotations

import json
import time
from pathlib import Path

import rclpy
import yaml
from ament_index_python.packages import get_package_share_directory
from rclpy.node import Node

from mlmpc_core.summary import load_campaign
from mlmpc_interfaces.msg import BatchEvent
from mlmpc_ros import names, qos

from .nodes import GRAPH, executable
from .processes import ChildCrashed, Children


class CampaignFailed(RuntimeError):
    pass


def write_config(cfg: dict, out_dir: Path) -> Path:
    """The resolved config every node reads, so all three agree (and the run is documented)."""
    path = out_dir / 'config.yaml'
    path.write_text(yaml.safe_dump(cfg, sort_keys=False))
    return path


def node_argv(name: str, config_file: Path, out_dir: Path, params: dict) -> list[str]:
    package, exe = GRAPH[name]
    argv = [executable(package, exe), '--ros-args',
            '--params-file', str(Path(get_package_share_directory(package)) / 'config'
                                 / f'{name}.yaml'),
            '-p', f'config_file:={config_file}']
    if name == 'learner':
        argv += ['-p', f'out_dir:={out_dir}']
    for key, value in params.get(name, {}).items():
        argv += ['-p', f'{key}:={value}']
    return argv


def run_ros(cfg: dict, out_dir, *, node_params: dict | None = None, progress=None,
            timeout_s: float | None = None) -> dict:
    """Run cfg['batches'] batches through the graph; returns the campaign (load_campaign).

    node_params: {'plant': {'timing_mode': 'realtime', ...}, ...} extra node parameters.
    progress(batch, n_batches, entry) is called as each batch is learned."""
    out_dir = Path(out_dir).resolve()
    out_dir.mkdir(parents=True, exist_ok=True)
    config_file = write_config(cfg, out_dir)
    n_batches = int(cfg['batches'])
    if timeout_s is None:
        timeout_s = 120.0 + 60.0 * n_batches
    done: dict = {}

    def on_event(ev: BatchEvent) -> None:
        detail = json.loads(ev.detail_json) if ev.detail_json else {}
        if detail.get('out_dir') != str(out_dir):
            return  # another campaign's learner on this domain
        if ev.event in (BatchEvent.END, BatchEvent.CAMPAIGN_DONE) and 'entry' in detail \
                and progress is not None:
            progress(ev.batch, n_batches, detail['entry'])
        if ev.event == BatchEvent.CAMPAIGN_DONE:
            done.update(detail)

    rclpy.init()
    node = Node('campaign_launcher')
    node.create_subscription(BatchEvent, names.LEARNER_EVENT, on_event, qos.EVENT)
    started = time.monotonic()
    try:
        with Children(out_dir / 'logs') as children:
            for name in GRAPH:
                children.start(name, node_argv(name, config_file, out_dir, node_params or {}))
            # who to look for if this launcher itself is killed hard
            (out_dir / 'logs' / 'pids.json').write_text(
                json.dumps({name: proc.pid for name, proc in children.procs.items()}))
            while not done:
                rclpy.spin_once(node, timeout_sec=0.05)
                try:
                    children.check_alive()
                except ChildCrashed as exc:
                    raise CampaignFailed(str(exc)) from None
                if time.monotonic() - started > timeout_s:
                    raise CampaignFailed(f'campaign not done after {timeout_s:.0f} s; node logs '
                                         f'in {out_dir / "logs"}')
            codes = children.stop_all()
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    if 'error' in done:
        raise CampaignFailed(f'learner stopped the campaign: {done["error"]}')
    campaign = load_campaign(out_dir)
    campaign['wall_s'] = time.monotonic() - started
    campaign['exit_codes'] = codes
    campaign['failures'] = done.get('failures', [])
    return campaign
