"""Trust-region SQP with ℓ1 penalties (the sco algorithm). Knows nothing of robots or terms."""

from casplan.sqp.model import NLProblem, RowInfo, RowKind
from casplan.sqp.params import SQPParams
from casplan.sqp.result import IterationRecord, SQPResult, SQPStatus
from casplan.sqp.solver import SQP

__all__ = [
    "SQP",
    "IterationRecord",
    "NLProblem",
    "RowInfo",
    "RowKind",
    "SQPParams",
    "SQPResult",
    "SQPStatus",
]
