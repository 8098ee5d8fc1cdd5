"""Flight logs: MCAP channel layout and schemas, writer, live capture, importers, reader, recover.

docs/log-layout.md describes the channels. The entry points:
`FlightRecorder` (write), `open_log` (read), `UdpCapture` (listen, relay),
`importers.import_file` (pcap, pcapng, ...), `recover.recover`.
"""

from airobots.recorder.flight_recorder import FlightRecorder, RecorderConfig, RecordStats
from airobots.recorder.reader import Datagram, Event, FlightLog, PacketArrays, open_log

__all__ = [
    "Datagram",
    "Event",
    "FlightLog",
    "FlightRecorder",
    "PacketArrays",
    "RecordStats",
    "RecorderConfig",
    "open_log",
]
