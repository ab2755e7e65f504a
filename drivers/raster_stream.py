"""One ``$RS`` raster stream in flight on a :class:`~drivers.serial_link.SerialLink`.

Starts the stream, turns its frames into whole rows, notices what breaks it (a lost or
garbled frame by its sequence number, a silent link, a row that does not fit) and ends it
cleanly with ``$RX``. Deciding what to do about a broken stream (resume, reconnect, give up) is
the driver's job (:mod:`drivers.serial_driver`).
"""

from __future__ import annotations

import dataclasses
import logging
import threading
from collections.abc import Generator

from drivers import protocol as p
from drivers.errors import (
    DeviceConnectionError,
    DeviceTimeoutError,
    LateReplyError,
    ProtocolError,
)
from drivers.interface import SampleBlock
from drivers.raster_rows import AxisUnits, RowAssembler, RowMismatch
from drivers.serial_link import SerialLink, event_from_frame

log = logging.getLogger(__name__)


def resumed(command: p.RasterCommand, row: int) -> p.RasterCommand:
    """``command`` starting at ``row`` (validated again, as every ``RasterCommand`` is)."""
    return dataclasses.replace(command, start_row=row)


class RasterStream:
    """The frames of one ``$RS`` from ``row`` on, assembled into whole rows.

    ``first_timeout_s`` bounds the wait for the first frame (it includes the move to the
    window), ``row_timeout_s`` every later wait. After :meth:`rows` returns, ``active`` says
    whether the head may still be streaming, ``end`` holds the END frame if one came, and
    ``broken`` says why the stream stopped short ("" if it did not).
    """

    def __init__(
        self,
        link: SerialLink,
        command: p.RasterCommand,
        row: int,
        axes: tuple[AxisUnits, AxisUnits],
        timeouts_s: tuple[float, float],
        abort: threading.Event,
    ) -> None:
        self.link = link
        self.command = resumed(command, row)
        self.first_timeout_s, self.row_timeout_s = timeouts_s
        self.abort = abort
        self.decoder = p.FrameDecoder()
        self.assembler = RowAssembler(command, 0, row, *axes)
        self.expected_seq = 0
        self.active = False
        self.end: p.EndFrame | None = None
        self.broken = ""
        self._start(command)

    @property
    def next_row(self) -> int:
        """The first row not yet received whole."""
        return self.assembler.next_row

    def _start(self, command: p.RasterCommand) -> None:
        try:
            ack = p.RasterAck.parse(self.link.exchange(self.command, retry=False))
            if (ack.rows, ack.cols) != (command.rows, command.cols):
                raise ProtocolError(
                    f"the head acknowledged a {ack.rows} x {ack.cols} raster, "
                    f"{command.rows} x {command.cols} was asked"
                )
        except (DeviceTimeoutError, ProtocolError) as err:
            # The ack was lost or garbled: a stream may be running. End it; the caller retries.
            self.link.write(p.encode_command(p.Command("$RX")))
            self.link.drain()
            self.broken = f"$RS reply unusable: {err}"
            return
        self.active = True
        self.assembler.scan_id = ack.scan_id
        self.decoder.feed(self.link.take_pending())

    def rows(self) -> Generator[SampleBlock, None, None]:
        """Whole rows as they complete, until END, a break, or an abort request."""
        if self.broken:
            return
        clock = self.link.clock
        timeout_s = self.first_timeout_s
        deadline = clock() + timeout_s
        while True:
            frame = self.decoder.next_frame()
            if frame is None:
                if self.abort.is_set():
                    return
                if clock() > deadline:
                    self.broken = f"no frame for {timeout_s:.3g} s"
                    return
                self.decoder.feed(self.link.read_chunk())
                continue
            timeout_s = self.row_timeout_s
            deadline = clock() + timeout_s
            if frame.seq != self.expected_seq & 0xFFFF:
                self.broken = f"frame {self.expected_seq} lost (got {frame.seq})"
                return
            self.expected_seq += 1
            block = self._handle(frame)
            if block is not None:
                yield block
            if not self.active or self.broken or self.abort.is_set():
                return

    def _handle(self, frame: p.Frame) -> SampleBlock | None:
        if isinstance(frame, p.SampleFrame):
            try:
                return self.assembler.add(frame)
            except RowMismatch as err:
                self.broken = str(err)
                return None
        if isinstance(frame, p.EventFrame):
            self.link.events.append(event_from_frame(frame))
        elif isinstance(frame, p.EndFrame):
            self.active = False
            self.end = frame
            self.link.feed_back(self.decoder.take_pending())
            if frame.status == p.EndStatus.COMPLETE and self.next_row < self.command.lines:
                self.broken = f"END after row {self.next_row - 1} of a complete scan"
        else:
            log.debug("reply frame during a stream: %r", frame.text)
        return None

    def stop(self) -> None:
        """Abort the stream and read up to its END, or confirm by ``$RQ`` that it is over.

        Raises
        ------
        DeviceConnectionError
            If the head answers neither (a dead link, or a head reset to another baud rate).
        """
        if not self.active:
            return
        link = self.link
        link.write(p.encode_command(p.Command("$RX")))
        deadline = link.clock() + self.row_timeout_s
        while link.clock() < deadline:
            frame = self.decoder.next_frame()
            if frame is None:
                self.decoder.feed(link.read_chunk())
                continue
            if isinstance(frame, p.EventFrame):
                link.events.append(event_from_frame(frame))
            if isinstance(frame, p.EndFrame):
                self.active = False
                link.feed_back(self.decoder.take_pending())
                return
        # No END: the stream had already ended (its END was lost) and "*" came in ASCII.
        link.drain()
        heard = link.received_bytes
        try:
            progress = link.query(p.Command("$RQ"), p.Progress.parse)
        except (DeviceTimeoutError, ProtocolError) as err:
            if isinstance(err, LateReplyError):
                raise
            if isinstance(err, ProtocolError) or link.received_bytes > heard:
                self.active = False  # given up on: the driver's safe stop halts the head
                raise ProtocolError(
                    "the head answers, but with garbled bytes: after $RX neither an END frame "
                    f"nor a readable $RQ reply came ({err}); the link corrupts what it carries: "
                    "check the cable, lower the baud rate, or look for electrical noise"
                ) from err
            raise DeviceConnectionError(
                f"the head stopped answering during a raster (no END after $RX, no $RQ): {err}"
            ) from err
        if progress.state == "RUNNING":
            raise ProtocolError("the head still reports a running raster after $RX")
        self.active = False
