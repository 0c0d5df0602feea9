"""The exceptions ersa raises, in one hierarchy.

Every message fits on one line and names where the problem is, so the command-line
interface can print it as it is. Library messages name library parameters (``duration``,
``v_range``), never command-line flags: the CLI adds the option's name when it maps an
option to a parameter (:attr:`InputError.parameter`).

``ErsaError``
    ``ConfigError``  a description file (TOML or CSV) is wrong: file, key, problem
    ``InputError``   an argument of an analysis is out of its range
        ``SimulationError``  a simulation's inputs cannot be run (dt, duration, wind)
    ``SolverError``  a numerical method failed on good input (an internal error)
    ``SynthesisInfeasible``  a design cannot meet a requirement: ``proven`` says whether a
                     certificate shows it impossible ("infeasible") or the method only
                     found no certificate that it can be met
        ``LMIInfeasible``  the ERA preset's vertex LMIs (:func:`ersa.lmi.design_gains`)

:attr:`ErsaError.exit_code` is the command line's exit code: 2 for a problem with the
input, 1 for an internal failure.
"""

from __future__ import annotations


class ErsaError(Exception):
    """Base class of the errors ersa reports to a user without a traceback."""

    exit_code = 2
    parameter: str | tuple[str, ...] | None = None
    """The parameter(s) at fault, or whose change is the remedy, when there are any."""


class ConfigError(ErsaError, ValueError):
    """A description file (TOML or CSV) holds a value ersa cannot use.

    Parameters
    ----------
    source : str
        The file (or other origin) of the bad value.
    key : str
        Dotted key of the value, e.g. ``section.mass`` or ``row 4, column chh_re``.
    problem : str
        What is wrong, in a few words.
    """

    def __init__(self, source: str, key: str, problem: str) -> None:
        self.source = source
        self.key = key
        self.problem = problem
        where = f"{source}: {key}" if key else source
        super().__init__(f"{where}: {problem}")


class InputError(ErsaError, ValueError):
    """An argument of an analysis is out of its range (e.g. a negative tolerance).

    Parameters
    ----------
    message : str
        The problem, naming the library parameter.
    parameter : str, optional
        The parameter at fault (e.g. ``"duration"``), so that a front end can name its
        own option for it instead.
    """

    def __init__(self, message: str, parameter: str | tuple[str, ...] | None = None) -> None:
        self.parameter = parameter
        super().__init__(message)


class SimulationError(InputError, RuntimeError):
    """A simulation could not be set up from its inputs (step, duration, wind record)."""


class SolverError(ErsaError, RuntimeError):
    """A numerical method (optimiser, root search, compiler) failed on valid input."""

    exit_code = 1


class SynthesisInfeasible(ErsaError):
    """A requirement the design cannot meet; names it and the best value found.

    Parameters
    ----------
    requirement : str
        ``"stability"``, ``"min_damping"``, ``"decay_rate"``, ``"max_input"``, ``"h2_max"``,
        ``"pole region"``.
    requested : float
        The requested value.
    feasible : float or None
        The best value the method certified, if any.
    detail : str
        What was tried and the remedy.
    proven : bool
        True: a certificate proves the requirement impossible ("infeasible"); False: the
        method found no certificate that it can be met ("no certificate").
    """

    def __init__(self, requirement: str, requested: float, feasible: float | None,
                 detail: str, proven: bool = False) -> None:
        self.requirement, self.requested, self.feasible = requirement, requested, feasible
        self.detail, self.proven = detail, proven
        best = "" if feasible is None else f"; the best certified value is about {feasible:.4g}"
        head = ("design infeasible: " if proven
                else "LMI design found no certificate that ")
        verb = "cannot be met" if proven else "can be met"
        super().__init__(f"{head}{requirement} = {requested:.4g} {verb}{best} ({detail})")


class LMIInfeasible(SynthesisInfeasible):
    """The ERA preset's vertex LMIs (:func:`ersa.lmi.design_gains`) have no solution; the
    message names the constraint set at the vertex ρ and a remedy."""

    def __init__(self, vertex: float, failed: str, suggestion: str, status: str,
                 parameter: tuple[str, ...] | None = None) -> None:
        self.vertex, self.failed, self.suggestion, self.status = vertex, failed, suggestion, \
            status
        self.parameter = parameter  # the settings a remedy changes
        self.requirement, self.requested, self.feasible = failed, float("nan"), None
        self.detail, self.proven = suggestion, False
        ErsaError.__init__(self, f"LMI synthesis infeasible at rho = {vertex:+g}: {failed} "
                                 f"({status}); {suggestion}")


# --------------------------------------------------------------------------- signals
class Terminated(BaseException):
    """SIGTERM, raised like Ctrl-C's KeyboardInterrupt so that a command stops cleanly:
    finished work is kept, temporary files are removed, workers are ended."""


_RECEIVED: list[int] = []
"""The signals (SIGINT, SIGTERM) received since :func:`clear_interrupt`. C++ solvers
(CasADi's IPOPT, CVODES) catch the exception a signal handler raises and return as if
stopped by the user, so the signal is recorded too and checked after each solve."""


def record_interrupt(signum: int) -> BaseException:
    """Note signal ``signum`` and return the exception it raises (KeyboardInterrupt for
    SIGINT, :class:`Terminated` for SIGTERM)."""
    _RECEIVED.append(signum)
    return _exception(signum)


def _exception(signum: int) -> BaseException:
    import signal

    return Terminated() if signum == signal.SIGTERM else KeyboardInterrupt()


def pending_interrupt() -> int | None:
    """The first signal received since :func:`clear_interrupt`, None if none."""
    return _RECEIVED[0] if _RECEIVED else None


def clear_interrupt() -> None:
    _RECEIVED.clear()


def raise_if_interrupted() -> None:
    """Raise the pending signal's exception: called after every solve that may have
    swallowed it, and before an output is written."""
    if _RECEIVED:
        raise _exception(_RECEIVED[0])
