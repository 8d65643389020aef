"""The run folder (`--out`): does it hold a campaign, may this run use it, and how.

A folder that holds a campaign is never silently reused: a plain run is refused (and the
folder left exactly as it was), `--force` removes the old campaign's files first,
`--resume` continues it with the very config it was started with. Nothing here needs ROS,
so the offline mode and the unit tests share it with the launcher.
"""
from __future__ import annotations

import hashlib
import json
import shutil
import uuid
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

import yaml

from mlmpc_core.atomic import write_json
from mlmpc_core.config import ConfigError, load_config
from mlmpc_ros.auth import KEY_FILE, AuthError, create_key_file, load_key

CONFIG = 'config.yaml'
SUMMARY = 'summary.json'
CAMPAIGN = 'campaign.json'

# Any of these means "a campaign ran here".
MARKER_FILES = (SUMMARY, CONFIG, CAMPAIGN)
MARKER_GLOBS = ('batch_*.mcap*',)
MARKER_DIRS = ('trajectories',)
# Everything a campaign writes, and so everything --force removes (nothing else).
OWN_FILES = (SUMMARY, CONFIG, CAMPAIGN, KEY_FILE)
OWN_GLOBS = ('batch_*.mcap*', 'model_batch_*.json', '*.png',
             f'.{SUMMARY}.*.tmp')  # the atomic writer's temporary of a killed run
OWN_DIRS = ('trajectories', 'logs')


class RunFolderError(ValueError):
    """This run may not use the folder as asked; the message says why and what to do."""


def campaign_files(out_dir) -> list[Path]:
    """The files and folders that make `out_dir` hold a campaign (empty: it holds none)."""
    out = Path(out_dir)
    if not out.is_dir():
        return []
    found = [out / n for n in MARKER_FILES if (out / n).exists()]
    found += [out / n for n in MARKER_DIRS if (out / n).is_dir()]
    for pattern in MARKER_GLOBS:
        found += sorted(out.glob(pattern))
    return found


def holds_campaign(out_dir) -> bool:
    return bool(campaign_files(out_dir))


def remove_campaign(out_dir) -> list[Path]:
    """--force: remove the files a campaign writes, and only those; returns what went."""
    out = Path(out_dir)
    gone = [out / n for n in OWN_FILES if (out / n).is_file()]
    for pattern in OWN_GLOBS:
        gone += [p for p in out.glob(pattern) if p.is_file()]
    for path in gone:
        path.unlink()
    for name in OWN_DIRS:
        if (out / name).is_dir():
            shutil.rmtree(out / name)
            gone.append(out / name)
    return gone


def config_diff(folder: dict, given: dict, prefix: str = '') -> list[str]:
    """Keys whose values differ, as 'dotted.key: X (folder) vs Y (given)', sorted."""
    lines = []
    for key in sorted(set(folder) | set(given), key=str):
        name = f'{prefix}{key}'
        a, b = folder.get(key, _MISSING), given.get(key, _MISSING)
        if isinstance(a, dict) and isinstance(b, dict):
            lines += config_diff(a, b, name + '.')
        elif a != b:
            lines.append(f'{name}: {_show(a)} (folder) vs {_show(b)} (given)')
    return lines


_MISSING = object()


def _show(value) -> str:
    if value is _MISSING:
        return '(absent)'
    return json.dumps(value, default=str)


def finished_batches(out_dir) -> list[int]:
    """Batches with an entry in summary.json (the learner writes it after each batch)."""
    path = Path(out_dir) / SUMMARY
    if not path.is_file():
        return []
    try:
        doc = json.loads(path.read_text())
        return sorted({int(e['batch']) for e in doc.get('batches', [])})
    except (ValueError, KeyError, TypeError, AttributeError) as exc:
        raise RunFolderError(f'{path} is not a readable summary ({exc}); '
                             f'use --force to start afresh') from None


@dataclass(frozen=True)
class RunPlan:
    """What a run does with its folder; deciding it changes nothing on disk."""
    out_dir: Path
    mode: str            # 'fresh' | 'force' | 'resume' | 'complete'
    cfg: object  # its Settings
    done: tuple = ()     # batches already in the summary (resume)

    @property
    def resume(self) -> bool:
        return self.mode in ('resume', 'complete')


def plan_run(out_dir, given_cfg, *, resume: bool = False,
             force: bool = False) -> RunPlan:
    """Decide how to use `out_dir`. given_cfg: the config of the command line (file and
    --set), None when the command gave neither (resume then uses the folder's)."""
    out = Path(out_dir).resolve()
    if resume and force:
        raise RunFolderError('--resume and --force exclude each other: --resume continues '
                             'the campaign in the folder, --force deletes it')
    if out.exists() and not out.is_dir():
        raise RunFolderError(f'{out} exists and is not a folder')
    held = campaign_files(out)
    if not resume:
        if held and not force:
            names = ', '.join(p.name for p in held[:4]) + (', ...' if len(held) > 4 else '')
            raise RunFolderError(
                f'{out} already holds a campaign ({names}); nothing was changed. '
                f'Use --resume to continue it, or --force to delete its files and start afresh')
        return RunPlan(out, 'force' if held else 'fresh',
                       given_cfg if given_cfg is not None else load_config(None, []))
    if not held:
        raise RunFolderError(f'--resume: {out} holds no campaign to continue')
    config_file = out / CONFIG
    if not config_file.is_file():
        raise RunFolderError(f'--resume: {out} has no {CONFIG}, so its config is unknown; '
                             f'use --force to start afresh')
    try:
        folder_cfg = load_config(config_file)
    except ConfigError as exc:
        raise RunFolderError(f'--resume: the folder\'s {CONFIG} is not usable: {exc}') from None
    if given_cfg is not None:
        diff = config_diff(folder_cfg.to_dict(), given_cfg.to_dict())
        if diff:
            raise RunFolderError(
                f'--resume: the config given differs from {config_file}:\n  '
                + '\n  '.join(diff)
                + '\nresume with the same config (or none: the folder\'s is used), '
                  'or use --force to start afresh')
    done = tuple(finished_batches(out))
    complete = set(range(1, int(folder_cfg.batches) + 1)) <= set(done)
    return RunPlan(out, 'complete' if complete else 'resume', folder_cfg, done)


# --- campaign identity ---------------------------------------------------------------------

@dataclass(frozen=True)
class Campaign:
    """Who the campaign's nodes are: the id every message carries and the HMAC key file."""
    campaign_id: str
    key_file: Path
    created: str


def check_key_file(path) -> Path:
    """A user's --key-file, read (never written) so a bad one stops the run before it
    changes anything."""
    path = Path(path).expanduser().resolve()
    try:
        load_key(path)
    except AuthError as exc:
        raise RunFolderError(f'--key-file: {exc}') from None
    return path


def provisioned_id(key_file, unit: str = '') -> str:
    """The campaign id of a provisioned key (of one unit of a fleet: each its own):
    every host given the key derives the same id with no word exchanged, and a host with
    another key another id."""
    key = load_key(check_key_file(key_file))
    return hashlib.sha256(b'mlmpc campaign id\0' + unit.encode() + b'\0' + key).hexdigest()[:16]


def new_campaign(out_dir, key_file=None, campaign_id: str | None = None) -> Campaign:
    """A fresh id in campaign.json (or campaign_id) and a fresh key (or the user's
    key_file, recorded)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    doc = {'campaign_id': campaign_id or uuid.uuid4().hex[:16],
           'created': datetime.now(timezone.utc).isoformat(timespec='seconds')}
    if key_file is not None:
        key = check_key_file(key_file)
        doc['key_file'] = str(key)
    else:
        key = create_key_file(out / KEY_FILE)
    write_json(out / CAMPAIGN, doc)
    return Campaign(doc['campaign_id'], key, doc['created'])


def load_campaign_identity(out_dir, key_file=None) -> Campaign | None:
    """The folder's campaign.json and key, for a resume; None if it has none."""
    out = Path(out_dir)
    path = out / CAMPAIGN
    if not path.is_file():
        return None
    try:
        doc = json.loads(path.read_text())
        campaign_id = str(doc['campaign_id'])
    except (ValueError, KeyError, TypeError) as exc:
        raise RunFolderError(f'{path} is not readable ({exc}); use --force to start '
                             f'afresh') from None
    recorded = Path(doc['key_file']) if doc.get('key_file') else out / KEY_FILE
    if key_file is not None and check_key_file(key_file) != recorded.resolve():
        raise RunFolderError(f'--key-file {key_file}: the campaign in {out} was started with '
                             f'the key {recorded}; resume with that one')
    key = check_key_file(recorded)
    return Campaign(campaign_id, key, str(doc.get('created', '')))


def prepare(plan: RunPlan, key_file=None, campaign_id: str | None = None) -> Campaign:
    """Make the folder ready for `plan`: the only step that changes it (not 'complete').
    A folder that cannot be written is a RunFolderError naming it. campaign_id: the id
    the campaign must have (provisioned_id: one campaign over hosts with their own
    folders); a folder holding another is refused."""
    try:
        campaign = _prepare(plan, key_file, campaign_id)
    except OSError as exc:
        raise RunFolderError(f'{plan.out_dir}: cannot write the campaign folder '
                             f'({exc.strerror or exc})') from None
    if campaign_id is not None and campaign.campaign_id != campaign_id:
        raise RunFolderError(f'{plan.out_dir} holds campaign {campaign.campaign_id}, not '
                             f'{campaign_id} of this key; use --force to start afresh')
    return campaign


def _prepare(plan: RunPlan, key_file=None, campaign_id=None) -> Campaign:
    if plan.mode == 'complete':
        raise ValueError('a complete campaign is not run again')
    if key_file is not None:
        check_key_file(key_file)  # before --force deletes anything
    if plan.mode == 'force':
        remove_campaign(plan.out_dir)
    if plan.resume:
        found = load_campaign_identity(plan.out_dir, key_file)
        if found is not None:
            return found
        # a folder from before campaign identities: this run makes its own
        return new_campaign(plan.out_dir, key_file, campaign_id)
    campaign = new_campaign(plan.out_dir, key_file, campaign_id)
    write_config(plan.cfg, plan.out_dir)
    return campaign


def write_config(cfg, out_dir) -> Path:
    """The resolved config every node reads, so all three agree (and the run is documented)."""
    path = Path(out_dir) / CONFIG
    path.write_text(yaml.safe_dump(cfg.to_dict(), sort_keys=False))
    return path
