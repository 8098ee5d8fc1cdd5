"""The flight-log file: channel layout, schemas and wire protobufs, the MCAP writer
(`mcap_out`) and scanner (`mcap_scan`), the reader every command uses, recover, info
and dump.

Below `recorder/` (which writes while flying) and `viewers/`; above `models/` and
`codecs/`. docs/log-layout.md describes the channels.
"""

from airobots.log.reader import Datagram, Event, FlightLog, PacketArrays, open_log

__all__ = [
    "Datagram",
    "Event",
    "FlightLog",
    "PacketArrays",
    "open_log",
]
