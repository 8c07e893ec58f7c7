"""A TCP relay between the two hosts that behaves like a network link (tests/multihost/netns.py).

This kernel has no netem qdisc, so the link's latency and faults are made here, in user space:
every chunk read from one side is delivered ``delay_s +- jitter_s`` later (uniform, seeded; order
kept per direction), ``stall(s)`` holds all data for ``s`` and then delivers it (a congested or
briefly dead link: nothing lost), ``reset(s)`` drops every connection and refuses new ones for
``s`` (a cable pulled and plugged back: what was in flight is lost, the client reconnects).
Runs an asyncio loop in a thread of the test process.
"""

from __future__ import annotations

import asyncio
import random
import threading


class Relay:
    def __init__(
        self,
        listen: tuple[str, int],
        target: tuple[str, int],
        delay_s: float = 0.002,
        jitter_s: float = 0.001,
        seed: int = 0,
        stall_every_s: float = 0.0,
        stall_s: float = 0.2,
    ) -> None:
        self.listen, self.target = listen, target
        self.delay_s, self.jitter_s = delay_s, jitter_s
        self.stall_every_s, self.stall_length_s = stall_every_s, stall_s
        self.rng = random.Random(seed)
        self.hold_until = 0.0  # loop time: nothing is delivered before it (stall)
        self.refuse_until = 0.0  # loop time: new connections are closed before it (reset)
        self.connections: set[tuple[asyncio.StreamWriter, asyncio.StreamWriter]] = set()
        self.accepted = 0
        self.refused = 0
        self.chunks = 0
        self.bytes = 0
        self.stalls = 0
        self.resets = 0
        self.loop = asyncio.new_event_loop()
        self._ready = threading.Event()
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name="relay", daemon=True)
        self._thread.start()
        self._ready.wait(5.0)
        if self._error is not None:
            raise self._error

    def _run(self) -> None:
        asyncio.set_event_loop(self.loop)
        try:
            self._server = self.loop.run_until_complete(asyncio.start_server(self._accept, *self.listen))
        except OSError as exc:
            self._error = exc
            self._ready.set()
            return
        if self.stall_every_s > 0:
            self.loop.call_later(self.stall_every_s, self._periodic_stall)
        self._ready.set()
        self.loop.run_forever()

    def _periodic_stall(self) -> None:
        self._hold(self.stall_length_s)
        self.loop.call_later(self.stall_every_s, self._periodic_stall)

    def _hold(self, seconds: float) -> None:
        self.stalls += 1
        self.hold_until = max(self.hold_until, self.loop.time() + seconds)

    async def _accept(self, r_in: asyncio.StreamReader, w_in: asyncio.StreamWriter) -> None:
        if self.loop.time() < self.refuse_until:
            self.refused += 1
            w_in.transport.abort()
            return
        try:
            r_out, w_out = await asyncio.open_connection(*self.target)
        except OSError:
            self.refused += 1
            w_in.transport.abort()
            return
        self.accepted += 1
        pair = (w_in, w_out)
        self.connections.add(pair)
        await asyncio.gather(self._pipe(r_in, w_out), self._pipe(r_out, w_in), return_exceptions=True)
        self.connections.discard(pair)
        for w in pair:
            w.transport.abort()

    async def _pipe(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        queue: asyncio.Queue = asyncio.Queue()

        async def deliver() -> None:
            while True:
                due, data = await queue.get()
                if data is None:
                    return
                while (wait := max(due, self.hold_until) - self.loop.time()) > 0:
                    await asyncio.sleep(wait)
                writer.write(data)
                await writer.drain()

        sender = asyncio.ensure_future(deliver())
        last_due = 0.0
        try:
            while data := await reader.read(65536):
                self.chunks += 1
                self.bytes += len(data)
                jitter = self.rng.uniform(-self.jitter_s, self.jitter_s)
                last_due = max(last_due, self.loop.time() + self.delay_s + jitter)  # keep the order
                queue.put_nowait((last_due, data))
        finally:
            queue.put_nowait((0.0, None))
            await asyncio.gather(sender, return_exceptions=True)
            writer.transport.abort()

    def stall(self, seconds: float) -> None:
        """Deliver nothing for ``seconds`` (then everything held, late): no connection drops."""
        self.loop.call_soon_threadsafe(self._hold, seconds)

    def reset(self, seconds: float) -> None:
        """Drop every connection now and refuse new ones for ``seconds``."""

        def go() -> None:
            self.resets += 1
            self.refuse_until = self.loop.time() + seconds
            for pair in list(self.connections):
                for w in pair:
                    w.transport.abort()

        self.loop.call_soon_threadsafe(go)

    def close(self) -> None:
        def go() -> None:
            self._server.close()
            for pair in list(self.connections):
                for w in pair:
                    w.transport.abort()
            self.loop.call_later(0.1, self.loop.stop)

        if self._error is None:
            self.loop.call_soon_threadsafe(go)
            self._thread.join(2.0)
