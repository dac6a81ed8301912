"""References, the hierarchical geometric controller and terminal policies."""
from .geometric import (MODE_HOLD, MODE_TRACK, ControllerState, ControlOutput,
                        GeometricController, geometric_law, lyapunov_V, lyapunov_W)
from .references import (CallableReference, CircleReference, LemniscateReference,
                         PointReference, Reference, as_reference)
from .terminal import TERMINAL_POLICIES, NoTerminal, TerminalHold, TerminalPolicy

__all__ = ["MODE_HOLD", "MODE_TRACK", "ControllerState", "ControlOutput", "GeometricController",
           "geometric_law", "lyapunov_V", "lyapunov_W", "CallableReference", "CircleReference",
           "LemniscateReference", "PointReference", "Reference", "as_reference",
           "TERMINAL_POLICIES", "NoTerminal", "TerminalHold", "TerminalPolicy"]
