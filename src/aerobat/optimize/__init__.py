"""Gait and pitch-gain optimisation (seed §IV-A, IV-B): problems, evaluators, CMA-ES."""

from aerobat.optimize.cmaes import Budget, run_cmaes
from aerobat.optimize.evaluators import (
    EvaluatorError,
    PoolEvaluator,
    RayEvaluator,
    SerialEvaluator,
    make_evaluator,
)
from aerobat.optimize.problems import (
    FAIL_PENALTY,
    ROBUST_COST,
    SEED_COST,
    Evaluation,
    Problem,
    SphereProblem,
    Weights,
    gait_problem,
    pitch_problem,
    seed_cost,
)

__all__ = [
    "FAIL_PENALTY",
    "ROBUST_COST",
    "SEED_COST",
    "Budget",
    "Evaluation",
    "EvaluatorError",
    "PoolEvaluator",
    "Problem",
    "RayEvaluator",
    "SerialEvaluator",
    "SphereProblem",
    "Weights",
    "gait_problem",
    "make_evaluator",
    "pitch_problem",
    "run_cmaes",
    "seed_cost",
]
