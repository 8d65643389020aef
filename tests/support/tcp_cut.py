"""A TCP relay between a client and a server on 127.0.0.1 that a test can cut, as a
host that becomes unreachable: while cut, open connections are dropped and new ones are
closed at once; after it, connections pass again. Runs on its own asyncio thread."""
from __future__ import annotations

import asyncio
import threading
import time


class TcpCut:
    def __init__(self, target_port: int, port: int):
        self.target_port, self.port = target_port, port
        self.cut_until = 0.0
        self.writers: set = set()
        self.loop = asyncio.new_event_loop()
        self.thread = threading.Thread(target=self.loop.run_forever, daemon=True)
        self.server = None

    def __enter__(self):
        self.thread.start()
        self.server = asyncio.run_coroutine_threadsafe(asyncio.start_server(
            self._relay, '127.0.0.1', self.port), self.loop).result(5)
        return self

    def __exit__(self, *exc):
        async def close():
            self.server.close()
            for w in list(self.writers):
                w.close()
        asyncio.run_coroutine_threadsafe(close(), self.loop).result(5)
        self.loop.call_soon_threadsafe(self.loop.stop)
        self.thread.join(5)

    def cut(self, seconds: float) -> None:
        """Unreachable for `seconds` from now."""
        self.cut_until = time.monotonic() + seconds

        def drop():
            for w in list(self.writers):
                w.transport.abort()
        self.loop.call_soon_threadsafe(drop)

    async def _relay(self, reader, writer):
        if time.monotonic() < self.cut_until:
            writer.transport.abort()
            return
        try:
            up_reader, up_writer = await asyncio.open_connection('127.0.0.1', self.target_port)
        except OSError:
            writer.close()
            return
        self.writers.update({writer, up_writer})

        async def pipe(src, dst):
            try:
                while data := await src.read(65536):
                    if time.monotonic() < self.cut_until:
                        break
                    dst.write(data)
                    await dst.drain()
            except (ConnectionError, OSError):
                pass
            finally:
                dst.transport.abort()
        await asyncio.gather(pipe(reader, up_writer), pipe(up_reader, writer))
        self.writers.difference_update({writer, up_writer})
