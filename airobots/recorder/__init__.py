"""What writes a flight log while flying: the flight recorder, live capture and relay,
importers, the simulator's own recording.

The file itself (layout, schemas, writer, reader, recover) is `airobots.log`;
docs/log-layout.md describes the channels. The entry points: `FlightRecorder`
(write), `UdpCapture` (listen, relay), `importers.import_file` (pcap, pcapng, ...).
"""

from airobots.recorder.flight_recorder import FlightRecorder, RecorderConfig, RecordStats

__all__ = [
    "FlightRecorder",
    "RecordStats",
    "RecorderConfig",
]
