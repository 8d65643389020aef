"""Files a reader sees whole or not at all: written under a temporary name in the same
folder (`.<name>.<random>.tmp`), flushed to disk, then renamed into place."""
from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path


def write_atomic(path, writer) -> Path:
    """writer(fh) writes the content to a binary file object; then it replaces `path`."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f'.{path.name}.', suffix='.tmp')
    try:
        with os.fdopen(fd, 'wb') as fh:
            writer(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def write_bytes(path, data: bytes) -> Path:
    return write_atomic(path, lambda fh: fh.write(data))


def write_json(path, doc, indent: int | None = 1) -> Path:
    """`doc` as JSON (indented by `indent`, None: compact) and a newline."""
    text = json.dumps(doc, indent=indent) + ('\n' if indent is not None else '')
    return write_bytes(path, text.encode())
