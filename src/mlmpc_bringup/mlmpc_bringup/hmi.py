"""The operator screen (mlmpc_hmi) as the launcher's fourth child: `mlmpc-campaign --hmi`.

It is started with the graph and ended with it, and it is not part of the campaign's
success: its death never fails the campaign and is not a fault of any batch (no
NODE_RESTARTED event, nothing in restarts.json). It is started again after a short
backoff, at most `max_restarts` times; not after exit code 2 (a bad parameter, or the port
is taken), which the same command line would only repeat.
"""
from __future__ import annotations

from pathlib import Path

from ament_index_python.packages import get_package_share_directory

from .nodes import executable
from .respawn import CONFIG_ERROR_EXIT

NAME = 'hmi'
PACKAGE, EXECUTABLE = 'mlmpc_hmi', 'hmi_node'
DEFAULT_PORT = 8088


def url(port: int) -> str:
    return f'http://127.0.0.1:{int(port)}/'


def hmi_argv(config_file: Path, out_dir: Path, port: int, campaign=None,
             params: dict | None = None) -> list[str]:
    """params: the screen's own parameters (e.g. users_file, from --hmi-users)."""
    argv = [executable(PACKAGE, EXECUTABLE), '--ros-args',
            '--params-file', str(Path(get_package_share_directory(PACKAGE)) / 'config'
                                 / 'hmi.yaml'),
            '-p', f'config_file:={config_file}', '-p', f'out_dir:={out_dir}',
            '-p', f'port:={int(port)}']
    if campaign is not None:
        quoted = "'" + str(campaign.campaign_id).replace("'", "''") + "'"
        argv += ['-p', f'campaign_id:={quoted}', '-p', f'auth_key_file:={campaign.key_file}']
    for name, value in (params or {}).items():
        argv += ['-p', f'{name}:={value}']
    return argv


class HmiChild:
    """The screen as one of `children` (processes.Children); the launcher's loop calls
    `on_exit` when it ended and `poll` every round."""

    def __init__(self, children, argv: list[str], port: int, notify, *,
                 backoff_s: float = 1.0, max_restarts: int = 5):
        self.children, self.argv, self.port, self.notify = children, argv, int(port), notify
        self.backoff_s, self.max_restarts = float(backoff_s), int(max_restarts)
        self.restarts = 0
        self.due_at: float | None = None

    @classmethod
    def launch(cls, children, config_file, out_dir, port, campaign, notify,
               append: bool = False, params: dict | None = None) -> 'HmiChild':
        child = cls(children, hmi_argv(config_file, out_dir, port, campaign, params), port,
                    notify)
        children.start(NAME, child.argv, append=append)
        notify(f'HMI: {url(port)}')
        return child

    def on_exit(self, pid: int, code: int, now: float) -> None:
        tail = self.children.log(NAME, tail=5)
        if code == CONFIG_ERROR_EXIT or self.restarts >= self.max_restarts:
            why = 'bad parameter or port taken' if code == CONFIG_ERROR_EXIT else \
                f'{self.restarts} restarts'
            self.notify(f'HMI (pid {pid}) exited with code {code} ({why}); not restarted; '
                        f'the campaign goes on:\n{tail}')
            return
        self.due_at = now + self.backoff_s
        self.notify(f'HMI (pid {pid}) exited with code {code}: restarting in '
                    f'{self.backoff_s:g} s')

    def poll(self, now: float) -> None:
        if self.due_at is not None and now >= self.due_at:
            self.due_at = None
            self.restarts += 1
            proc = self.children.restart(NAME, banner=f'restart {self.restarts}')
            self.notify(f'HMI restarted (pid {proc.pid}): {url(self.port)}')
