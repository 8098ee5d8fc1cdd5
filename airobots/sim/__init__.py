"""The PyBullet simulator of the DFMAV and its delta manipulator, on the AIRobots UDP protocol.

In-process API:

- `Simulator(vehicle, scene, SimOptions())`: the world; `apply(packet)`,
  `step(command=None) -> SimOutput` (or its parts `advance()`,
  `telemetry(on_pose=None)`, `notify_listeners()`), `reset()`, `listeners`
  (per-period hooks `f(time_ns, simulator)`), handles `client`, `body_id`, `LINKS`.
- `SimButtons(simulator)`: command packets in, with the WRENCH buttons acted
  on (resets, dropped waypoints; `listeners` hear every press edge).
- `SimServer(simulator, ServerOptions(...), packet_tap=None, log=None)`: the
  UDP loop in real time or lockstep; `run()` or `start()` / `stop()` / `join()`,
  `stats()`, its `buttons`. `packet_tap(direction, data, src, dst, time_ns, reason)` sees every
  datagram in ('in', with its rejection's reason or None) and out ('out').

See `airobots.sim.simulator` and `airobots.sim.server` for the details.
"""

# first: PyBullet loads with its build-time banner kept off stdout
import airobots.sim.quiet_bullet  # noqa: F401  # isort: skip
from airobots.sim.body import LINKS, BodyIndices
from airobots.sim.buttons import ButtonListener, SimButtons
from airobots.sim.endpoints import Address, PacketTap, SimEndpoints
from airobots.sim.manipulator import EeCommand
from airobots.sim.server import ServerOptions, SimServer, SimStats
from airobots.sim.simulator import (
    ENGINE_OFF,
    PERIOD_NS,
    EeState,
    SimOptions,
    SimOutput,
    Simulator,
    StepListener,
    TrueVehicleState,
    VehicleCommand,
)

__all__ = [
    "ENGINE_OFF",
    "LINKS",
    "PERIOD_NS",
    "Address",
    "BodyIndices",
    "ButtonListener",
    "EeCommand",
    "EeState",
    "PacketTap",
    "ServerOptions",
    "SimButtons",
    "SimEndpoints",
    "SimOptions",
    "SimOutput",
    "SimServer",
    "SimStats",
    "Simulator",
    "StepListener",
    "TrueVehicleState",
    "VehicleCommand",
]
