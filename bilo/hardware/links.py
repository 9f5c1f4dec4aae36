"""Line-oriented links to the rig: the board's serial line and the cart's breath stream.

Every link is polled without blocking (`poll` returns the complete lines received so far), so
one thread can watch the board and the cart together and keep the board's 2-second watchdog fed.
The cart stream may be ``tcp://HOST:PORT``, ``file:PATH`` (a file the cart's software keeps
appending to) or a serial device path.
"""

import select
import socket
import time
from abc import ABC, abstractmethod
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from bilo.errors import ConfigError, RunError
from bilo.hardware.protocol import BAUD

_READ_CHUNK = 65536


class LineLink(ABC):
    """A link that delivers text lines (with their newline) and may send them."""

    def __init__(self) -> None:
        self._buffer = b""

    @abstractmethod
    def _read_available(self) -> bytes:
        """Bytes received since the last call, without blocking; raises `RunError` if lost."""

    def write(self, line: str) -> None:
        raise RunError(f"{self} is read-only")

    def fileno(self) -> int | None:
        """A descriptor to wait on with select, or None if the link must be polled."""
        return None

    def poll(self) -> list[str]:
        """Complete lines received since the last poll (a partial last line waits for the rest)."""
        self._buffer += self._read_available()
        *lines, self._buffer = self._buffer.split(b"\n")
        return [line.decode("ascii", errors="replace") + "\n" for line in lines]

    def close(self) -> None:  # noqa: B027 - links without resources need nothing
        """Release the link."""


class SerialLink(LineLink):
    """A serial device (or any pyserial URL, e.g. ``loop://``) at 115200 8N1, no flow control."""

    def __init__(self, port: str, baudrate: int = BAUD) -> None:
        super().__init__()
        import serial  # only the rig needs pyserial at run time

        try:
            self._serial: Any = serial.serial_for_url(
                port,
                baudrate=baudrate,
                bytesize=8,
                parity="N",
                stopbits=1,
                timeout=0,
                xonxoff=False,
                rtscts=False,
            )
        except (serial.SerialException, ValueError) as exc:
            raise RunError(f"cannot open serial port {port!r}: {exc}") from exc
        self.name = port

    def _read_available(self) -> bytes:
        try:
            data: bytes = self._serial.read(_READ_CHUNK)
        except OSError as exc:
            raise RunError(f"serial port {self.name!r} lost: {exc}") from exc
        return data

    def write(self, line: str) -> None:
        try:
            self._serial.write(line.encode("ascii"))
            self._serial.flush()
        except OSError as exc:
            raise RunError(f"serial port {self.name!r} lost: {exc}") from exc

    def fileno(self) -> int | None:
        try:
            return int(self._serial.fileno())
        except (AttributeError, OSError, ValueError):
            return None

    def close(self) -> None:
        self._serial.close()

    def __str__(self) -> str:
        return f"serial {self.name}"


class TcpLink(LineLink):
    """A TCP client connection, e.g. to the cart PC's breath server."""

    def __init__(self, host: str, port: int, connect_timeout_s: float = 5.0) -> None:
        super().__init__()
        try:
            self._sock = socket.create_connection((host, port), timeout=connect_timeout_s)
        except OSError as exc:
            raise RunError(f"cannot connect to tcp://{host}:{port}: {exc}") from exc
        self._sock.setblocking(False)
        self.name = f"tcp://{host}:{port}"
        self._closed_by_peer = False

    def _read_available(self) -> bytes:
        chunks = []
        while True:
            try:
                data = self._sock.recv(_READ_CHUNK)
            except (BlockingIOError, InterruptedError):
                break
            except OSError as exc:
                raise RunError(f"{self.name} lost: {exc}") from exc
            if not data:
                self._closed_by_peer = True
                break
            chunks.append(data)
        if self._closed_by_peer and not chunks:
            raise RunError(f"{self.name} closed by the cart")
        return b"".join(chunks)

    def write(self, line: str) -> None:
        self._sock.sendall(line.encode("ascii"))

    def fileno(self) -> int | None:
        return self._sock.fileno()

    def close(self) -> None:
        self._sock.close()

    def __str__(self) -> str:
        return self.name


class FileLink(LineLink):
    """A file that another program keeps appending to, read from its start like ``tail -f``."""

    def __init__(self, path: Path) -> None:
        super().__init__()
        try:
            self._file = path.open("rb")
        except OSError as exc:
            raise RunError(f"cannot open breath file {str(path)!r}: {exc}") from exc
        self.name = f"file:{path}"

    def _read_available(self) -> bytes:
        return self._file.read()

    def close(self) -> None:
        self._file.close()

    def __str__(self) -> str:
        return self.name


def open_breath_stream(url: str) -> LineLink:
    """The cart's stream from ``tcp://HOST:PORT``, ``file:PATH`` or a serial device."""
    if url.startswith("tcp://"):
        host, sep, port = url[len("tcp://") :].rpartition(":")
        if not sep or not host or not port.isdigit():
            raise ConfigError(f"breaths must be tcp://HOST:PORT (got {url!r})")
        return TcpLink(host, int(port))
    if url.startswith("file:"):
        return FileLink(Path(url[len("file:") :]))
    return SerialLink(url)


def wait(links: Sequence[LineLink], timeout_s: float) -> None:
    """Sleep until a link may have data or `timeout_s` passes (select where links allow it)."""
    fds = [fd for link in links if (fd := link.fileno()) is not None]
    if len(fds) == len(links) and fds:
        select.select(fds, [], [], timeout_s)
    else:
        time.sleep(min(timeout_s, 0.005))
