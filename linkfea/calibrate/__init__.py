"""Stiffness identification (``linkfea calibrate``): fit unknown dimensions, moduli and actuator
stiffnesses of a study to measured or published stiffness.

Stages: :func:`load_calibration` (:mod:`.calfile`: the file, validated before anything runs) →
:class:`Model` (:mod:`.model`: parameters → predicted targets through closed-form link models,
:mod:`.closedform`, and linkfea's VJM) → :func:`fit` (:mod:`.fit`: weighted least squares on
logs, several starts, identifiability) → :func:`confirm` (:mod:`.confirm`: FEA of the fitted
links through the cache) → :func:`write_outputs` (:mod:`.report`).  :func:`run` chains them.
"""

from __future__ import annotations

from .calfile import Calibration, FreeParameter, Target, load_calibration
from .fit import FitResult, fit
from .model import Model, statistic

__all__ = ["Calibration", "FitResult", "FreeParameter", "Model", "Target", "fit", "load_calibration", "statistic"]
