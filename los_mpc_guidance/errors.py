"""The package's exceptions, in one place.

Library code raises these; boundaries (nodes, command-line tools) translate them into a clear
message and an exit code. Each names what is wrong and, for parameters, the rule it breaks.
"""

from __future__ import annotations


class GuidanceError(Exception):
    """Base class of every error raised on purpose by los_mpc_guidance."""


class ParameterError(GuidanceError, ValueError):
    """A parameter value breaks a rule (a range, Assumption 1, Theorem 1, ...).

    The message names the parameter, the value and the rule, e.g.
    ``stability.delta1 = 3.0 breaks Theorem 1: Delta1 must exceed 2 X_d / Y_d = 3.0968``.
    """


class InputError(GuidanceError, ValueError):
    """A measurement or command cannot be used (NaN/inf, bad quaternion, wrong frame, ...)."""


class SolverError(GuidanceError, RuntimeError):
    """The MPC solver could not be built or called (not raised for an unsuccessful solve:
    a failed solve is a result with a status, and the caller picks the fallback)."""


class BagError(GuidanceError, OSError):
    """A bag is missing, empty, corrupt or truncated, or cannot be written."""


class BagNotFoundError(BagError, FileNotFoundError):
    """The bag path does not exist, or a bag directory holds no MCAP file."""


class BagEmptyError(BagError):
    """The bag (or MCAP file) holds no readable message at all (zero bytes, header only, ...)."""


class BagCorruptError(BagError):
    """The data is not MCAP, or a record cannot be decoded (bad magic, CRC mismatch, ...)."""


class BagTruncatedError(BagError):
    """An MCAP file ends early (no footer/summary: a recorder killed with ``kill -9``, a copy
    cut short). What comes before the damage can still be read; ``los_mpc_bag recover``
    rebuilds the summary and ``metadata.yaml``."""


class TuneSpecError(ParameterError):
    """A tuning spec (``los_mpc_tune``) or one of its options is not valid: an unknown key, a
    range the wrong way round, NaN, a search range that leaves out the paper's value, ... The
    message starts with the path of the offending key (``search.k_y.low: ...``). Raised before
    any run starts."""


class SpecError(ParameterError):
    """A campaign spec is not valid: an unknown key, a value out of range, NaN, a model that
    breaks Theorem 1, ... The message starts with the path of the offending key in the spec
    (``random.factors.y0.uniform[1]: ...``). Raised before any scenario runs."""


class CampaignError(GuidanceError):
    """A campaign cannot run or resume: an output folder that holds another spec's results, an
    engine that is not available, a results table that cannot be read."""
