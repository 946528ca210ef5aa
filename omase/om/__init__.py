"""OpenMDAO layer of omase: components, the ASE design group, the paper's driver, report plugin.

The components hold no numerics of their own: they map core functions and core derivatives
(``omase.statespace``, ``omase.stability``, ``omase.structure``, ``omase.static_aeroelastic``,
``omase.objective``) onto OpenMDAO inputs, outputs and partials.
"""

from .control import ControlEffectivenessComp, DependentGainComp, RollMomentComp
from .damping import DampingKSComp, MarginDampingKSComp
from .design_modes import DesignModeOptimisation, optimise_design_modes
from .disk import DiskMarginsComp
from .driver import SteepestDescentDriver
from .flutter import FlutterComp, MatchedFlutterComp
from .group import ASEDesignGroup, problem_from_case
from .margins import MarginsComp
from .multipoint import FlightCondition, optimise_verified_conditions, problem_from_cases, verify_conditions
from .objective import ObjectiveComp
from .statespace import StateSpaceComp
from .structure import GeneralizedStructureComp, StructuralModificationComp
from .verified import VerifiedOptimisation, optimise_verified, verify_design

__all__ = [
    "DampingKSComp",
    "ASEDesignGroup",
    "ControlEffectivenessComp",
    "DependentGainComp",
    "FlutterComp",
    "MatchedFlutterComp",
    "GeneralizedStructureComp",
    "MarginsComp",
    "MarginDampingKSComp",
    "DiskMarginsComp",
    "ObjectiveComp",
    "RollMomentComp",
    "StateSpaceComp",
    "StructuralModificationComp",
    "SteepestDescentDriver",
    "problem_from_case",
    "problem_from_cases",
    "FlightCondition",
    "optimise_verified_conditions",
    "verify_conditions",
    "optimise_verified",
    "optimise_design_modes",
    "DesignModeOptimisation",
    "verify_design",
    "VerifiedOptimisation",
]
