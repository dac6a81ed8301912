"""Controllers: the paper's geometric law (27)-(37), its gains and terminal policies."""
from .gains import DEFAULT_GAINS, Gains
from .geometric import GeometricController, geometric_law, lyapunov_V, lyapunov_W
from .terminal import TERMINAL_POLICIES, NoTerminal, TerminalHold

__all__ = ["Gains", "DEFAULT_GAINS", "GeometricController", "geometric_law", "lyapunov_V", "lyapunov_W",
           "NoTerminal", "TerminalHold", "TERMINAL_POLICIES"]
