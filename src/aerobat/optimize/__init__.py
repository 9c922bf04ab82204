"""Gait and pitch-gain optimisation (seed §IV-A, IV-B): problems, evaluators, CMA-ES."""

from aerobat.optimize.cmaes import (
    DEFAULT_ROLLOUTS,
    GAIT_ROLLOUTS,
    PITCH_ROLLOUTS,
    Budget,
    run_cmaes,
)
from aerobat.optimize.evaluators import (
    EvaluatorError,
    PoolEvaluator,
    RayAddressError,
    RayEvaluator,
    SerialEvaluator,
    check_ray_address,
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
    "DEFAULT_ROLLOUTS",
    "FAIL_PENALTY",
    "GAIT_ROLLOUTS",
    "PITCH_ROLLOUTS",
    "ROBUST_COST",
    "SEED_COST",
    "Budget",
    "Evaluation",
    "EvaluatorError",
    "PoolEvaluator",
    "Problem",
    "RayAddressError",
    "RayEvaluator",
    "SerialEvaluator",
    "SphereProblem",
    "Weights",
    "check_ray_address",
    "gait_problem",
    "make_evaluator",
    "pitch_problem",
    "run_cmaes",
    "seed_cost",
]
