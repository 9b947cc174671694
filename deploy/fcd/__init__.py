"""FCD (force control device): serial protocol, driver and emulator launcher."""

from deploy.fcd.driver import FcdDisconnected, FcdDriver, FcdError, FcdRejected, FcdTimeout
from deploy.fcd.emulator import EmulatorError, FcdEmulator, PlantState
from deploy.fcd.protocol import CmdResult, Fault, Flag, State, Telemetry

__all__ = [
    "CmdResult", "EmulatorError", "Fault", "FcdDisconnected", "FcdDriver", "FcdEmulator",
    "FcdError", "FcdRejected", "FcdTimeout", "Flag", "PlantState", "State", "Telemetry",
]
