"""USB identities of the servo boards the kit is driven by, and finding them among the serial ports.

The kit's Arduino and the MegaPi show up as USB serial ports whose vendor and product ids (VID:PID)
name the USB chip: an Arduino with its own USB controller (Arduino's VID 0x2341, or 0x2A03 for
the boards once sold under arduino.org), a clone or a MegaPi with a WCH CH340/CH341 converter
(the MegaPi's USB chip), or an FTDI or Silicon Labs converter. :func:`find_servo_ports` lists the
ports with pyserial's ``serial.tools.list_ports``, which reads them from sysfs on Linux, IOKit on
macOS and SetupAPI on Windows (``/dev/ttyACM0``, ``/dev/cu.usbmodem14101``, ``COM3``), and ranks
those whose identity is known.

Sources of the table: the ``vid``/``pid`` entries of Arduino's AVR core (``boards.txt`` of
ArduinoCore-avr), the id tables of the Linux USB serial drivers (``ch341.c``, ``ftdi_sio_ids.h``,
``cp210x.c``), and Makeblock's MegaPi page (a CH340G USB-serial chip, driver "CH340").
"""

from __future__ import annotations

import dataclasses

__all__ = ["KNOWN_BOARDS", "BoardIdentity", "SerialPortInfo", "find_servo_ports", "list_serial_ports"]


@dataclasses.dataclass(frozen=True)
class BoardIdentity:
    """One known USB identity.

    Parameters
    ----------
    vid, pid : int
        USB vendor and product id.
    name : str
        What it is.
    protocol : {"kit", "megapi", "either"}
        Which of the package's protocols the board most likely speaks.
    rank : int
        Preference when several ports match (lower first): a board's own USB controller before a
        generic converter.
    source : str
        Where the identity comes from.
    """

    vid: int
    pid: int
    name: str
    protocol: str
    rank: int
    source: str


_ARDUINO = "ArduinoCore-avr boards.txt"
KNOWN_BOARDS: tuple[BoardIdentity, ...] = (
    BoardIdentity(0x2341, 0x0043, "Arduino Uno", "kit", 0, _ARDUINO),
    BoardIdentity(0x2341, 0x0001, "Arduino Uno", "kit", 0, _ARDUINO),
    BoardIdentity(0x2A03, 0x0043, "Arduino Uno (arduino.org)", "kit", 0, _ARDUINO),
    BoardIdentity(0x2341, 0x0243, "Arduino Uno", "kit", 0, _ARDUINO),
    BoardIdentity(0x2341, 0x0010, "Arduino Mega 2560", "kit", 0, _ARDUINO),
    BoardIdentity(0x2341, 0x0042, "Arduino Mega 2560", "kit", 0, _ARDUINO),
    BoardIdentity(0x2A03, 0x0042, "Arduino Mega 2560 (arduino.org)", "kit", 0, _ARDUINO),
    BoardIdentity(0x2341, 0x8036, "Arduino Leonardo", "kit", 0, _ARDUINO),
    BoardIdentity(0x2341, 0x8037, "Arduino Micro", "kit", 0, _ARDUINO),
    BoardIdentity(0x2341, 0x0058, "Arduino Nano Every", "kit", 0, "ArduinoCore-megaavr boards.txt"),
    BoardIdentity(0x1A86, 0x7523, "WCH CH340/CH341 (MegaPi, Arduino clones)", "either", 1,
                  "Linux ch341.c; Makeblock MegaPi (CH340G)"),
    BoardIdentity(0x1A86, 0x5523, "WCH CH341 (serial mode)", "either", 1, "Linux ch341.c"),
    BoardIdentity(0x1A86, 0x55D4, "WCH CH9102 (newer clones)", "either", 1,
                  "Linux cdc-acm/ch9102 ids"),
    BoardIdentity(0x0403, 0x6001, "FTDI FT232R (Nano clones, Duemilanove)", "either", 2,
                  "Linux ftdi_sio_ids.h"),
    BoardIdentity(0x10C4, 0xEA60, "Silicon Labs CP210x", "either", 2, "Linux cp210x.c"),
)


@dataclasses.dataclass(frozen=True)
class SerialPortInfo:
    """A serial port as listed, with its known identity if any.

    Parameters
    ----------
    device : str
        What to open (``/dev/ttyACM0``, ``COM3``).
    vid, pid : int or None
        USB ids (None for a non-USB port).
    description : str
        The system's description.
    serial_number : str or None
        The USB serial number.
    board : BoardIdentity or None
        The matching entry of :data:`KNOWN_BOARDS`.
    """

    device: str
    vid: int | None
    pid: int | None
    description: str
    serial_number: str | None
    board: BoardIdentity | None

    @property
    def usb_id(self) -> str:
        """``VID:PID`` in hex, or "no USB id"."""
        if self.vid is None or self.pid is None:
            return "no USB id"
        return f"{self.vid:04X}:{self.pid:04X}"


def _identity(vid, pid) -> BoardIdentity | None:
    for board in KNOWN_BOARDS:
        if board.vid == vid and board.pid == pid:
            return board
    return None


def list_serial_ports(lister=None) -> list[SerialPortInfo]:
    """Every serial port of the machine (pyserial's listing), with its known identity.

    Parameters
    ----------
    lister : callable or None
        Returns objects with ``device``, ``vid``, ``pid``, ``description``, ``serial_number``
        (default ``serial.tools.list_ports.comports``; tests pass their own).
    """
    if lister is None:
        from serial.tools import list_ports

        lister = list_ports.comports
    out = []
    for port in lister():
        vid, pid = getattr(port, "vid", None), getattr(port, "pid", None)
        out.append(SerialPortInfo(device=str(port.device), vid=vid, pid=pid,
                                  description=str(getattr(port, "description", "") or ""),
                                  serial_number=getattr(port, "serial_number", None),
                                  board=_identity(vid, pid)))
    return out


def find_servo_ports(lister=None) -> list[SerialPortInfo]:
    """The ports whose USB identity is a known servo board, best candidates first.

    Parameters
    ----------
    lister : callable or None
        As for :func:`list_serial_ports`.
    """
    ports = [p for p in list_serial_ports(lister) if p.board is not None]
    return sorted(ports, key=lambda p: (p.board.rank, p.device))
