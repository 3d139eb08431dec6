"""Calibrate the simulated surgeon on manual control (FC) only, with simulation-based inference.

Manual control is the one condition of the paper's studies without an agent: it measures the person and the device
alone. This package fits a few population-level factors of :class:`~cosurgeon.operators.simulated.SurgeonParams` to
the paper's FC numbers, and nothing else, so that what the calibrated surgeons then do under SUP, SEG-S and SEG-A is a
prediction (:mod:`cosurgeon.study.predict`), not a fit.

**The free parameters** (:data:`KNOBS`, four): each multiplies a group of every participant's own parameters, so the
population keeps its spread (:class:`~cosurgeon.operators.population.SurgeonPopulation`):

- ``pause_scale``: the cognitive pauses (``planning_time``, ``hesitation``, ``relook_time``);
- ``movement_scale``: every movement's duration (``fitts_a`` and ``fitts_b`` times it, ``max_hand_speed`` divided);
- ``perception_scale``: the position and angle estimation noise (``perception_sd``, ``yaw_sd``);
- ``clutch_scale``: the time spent at each clutch press (``clutch_dwell``).

**The data** (:data:`FC_TARGETS`): the paper's FC numbers, quoted in each target. Only FC: a test checks that the
calibration runs FC trials alone and reads no other mode's number.

**The method**: neural posterior estimation (NPE) from the ``sbi`` library (``pip install 'cosurgeon[calibrate]'``).
Parameters are drawn from a log-uniform prior; each draw simulates a small FC study (``people`` participants, the
protocol's FC conditions) and is summarised by the same statistics the paper reports; NPE learns the posterior from
these pairs and is evaluated at the paper's values. The simulations go through the backend seam
(:mod:`cosurgeon.backend`: local processes by default, Ray when asked), and each one is appended to a JSON-lines
cache as it lands, so an interrupted calibration resumes. A posterior predictive check then simulates FC again at
posterior draws and puts the result beside the paper.

The result (:class:`Calibration`) is versioned JSON (:data:`SCHEMA`, :data:`SCHEMA_VERSION`); the shipped ones are in
``cosurgeon/study/calibrations/`` with the command that made them (:func:`load_calibration`).
"""

from __future__ import annotations

from cosurgeon.study.calibration.fit import CalibrationConfig, calibrate
from cosurgeon.study.calibration.knobs import KNOBS, Knob, factory_for
from cosurgeon.study.calibration.plot import plot_calibration
from cosurgeon.study.calibration.result import (
    DEFAULT_CALIBRATIONS,
    SCHEMA,
    SCHEMA_VERSION,
    Calibration,
    CalibrationError,
    load_calibration,
    shipped_calibration_path,
)
from cosurgeon.study.calibration.simulation import BLOCK_TIME_BUDGET_S, fc_conditions, simulate_fc
from cosurgeon.study.calibration.targets import FC_TARGETS, READINGS, FCTarget, fc_summary

__all__ = [
    "BLOCK_TIME_BUDGET_S",
    "DEFAULT_CALIBRATIONS",
    "FC_TARGETS",
    "KNOBS",
    "READINGS",
    "SCHEMA",
    "SCHEMA_VERSION",
    "Calibration",
    "CalibrationConfig",
    "CalibrationError",
    "FCTarget",
    "Knob",
    "calibrate",
    "factory_for",
    "fc_conditions",
    "fc_summary",
    "load_calibration",
    "plot_calibration",
    "shipped_calibration_path",
    "simulate_fc",
]
