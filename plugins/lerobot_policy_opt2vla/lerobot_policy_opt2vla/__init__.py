"""Registers the planner with LeRobot: importing the configuration registers ``opt2vla_vla``; LeRobot then finds
``Opt2VlaPolicy`` in ``opt2vla.vla.modeling_opt2vla`` and its processors in ``opt2vla.vla.processor_opt2vla``."""

from opt2vla.vla.configuration_opt2vla import Opt2VlaConfig
from opt2vla.vla.modeling_opt2vla import Opt2VlaPolicy
from opt2vla.vla.processor_opt2vla import make_opt2vla_vla_pre_post_processors

__all__ = ["Opt2VlaConfig", "Opt2VlaPolicy", "make_opt2vla_vla_pre_post_processors"]
