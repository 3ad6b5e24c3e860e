"""The paper's experiments as library functions: the protocol, the world (towns, fields), the driving and
localization experiments, the report, and ``reproduce`` that runs them all as cached stages.

The examples and ``nerfgym reproduce`` call these; each experiment takes its protocol and returns its rows.
"""

from nerfgym.experiments.driving import DATA, PAPER_METHODS, deploy_row, driving_experiment
from nerfgym.experiments.localization import localization_experiment
from nerfgym.experiments.protocol import DrivingProtocol, LocalizationProtocol, Protocol
from nerfgym.experiments.reproduce import reproduce

__all__ = ["DATA", "PAPER_METHODS", "DrivingProtocol", "LocalizationProtocol", "Protocol", "deploy_row",
           "driving_experiment", "localization_experiment", "reproduce"]
