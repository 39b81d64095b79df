"""SOS layer: S-procedure certificates, bases, compilation to an SDP, solving, checking."""
from .program import (CompileOptions, CompiledProgram, ProgramSize, Putinar, SOSProblem,
                      Solution, compile_problem)
from .solvers import SOLVERS, Status, available_solvers
from .check import ConditionCheck, ProgramCheck, check_solution
from .exact import ExactReport, exact_certificate

__all__ = ["CompileOptions", "CompiledProgram", "ProgramSize", "Putinar", "SOSProblem",
           "Solution", "compile_problem", "SOLVERS", "Status", "available_solvers",
           "ConditionCheck", "ProgramCheck", "check_solution", "ExactReport",
           "exact_certificate"]
