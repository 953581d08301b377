"""The case: frozen dataclasses that hold every default (:mod:`.schema`), reading,
``--set`` overrides and writing of case files (:mod:`.toml_io`), one value against its
rule (:mod:`.values`), the table of named choices (:mod:`.registry`) and the case
reference generated from the schema (:mod:`.reference`).

Other modules import from here::

    from almansi.config import Case, load_case, case_from_dict, override_case, case_to_toml
"""
from almansi.config.registry import CHOICES, Registry, check_name, valid_names
from almansi.config.schema import (CA_MAX, CASE_FILE, MOVED_KEYS, NEWTON_TOL_FRACTION,
                                   NEWTON_TOL_MAX, SECTION_ORDER, SECTIONS,
                                   SURFACE_NODES_MAX, SURFACE_TURN_CIRCLE, Case, ChannelConfig,
                                   ExperimentalConfig, FlowConfig, MachineConfig, MeshConfig,
                                   OutputConfig, ParticleConfig, SolverConfig, TimeConfig)
from almansi.config.checks import check_case, periodic_distance
from almansi.config.toml_io import (apply_overrides, case_from_dict, case_notes, case_to_toml,
                                    input_file, load_case, override_case, read_toml, tomllib,
                                    toml_value)
from almansi.config.values import describe_value, unknown_message
from almansi.errors import CaseError, UnknownName

__all__ = [
    "CA_MAX", "CASE_FILE", "CHOICES", "MOVED_KEYS", "NEWTON_TOL_FRACTION", "NEWTON_TOL_MAX",
    "SECTIONS", "SECTION_ORDER", "SURFACE_NODES_MAX", "SURFACE_TURN_CIRCLE",
    "Case", "CaseError", "ChannelConfig", "ExperimentalConfig", "FlowConfig",
    "MachineConfig", "MeshConfig", "OutputConfig", "ParticleConfig", "Registry",
    "SolverConfig", "TimeConfig", "UnknownName",
    "apply_overrides", "case_from_dict", "case_notes", "case_to_toml", "check_case",
    "check_name", "describe_value", "input_file", "load_case", "override_case",
    "periodic_distance", "read_toml", "toml_value", "tomllib", "unknown_message",
    "valid_names",
]
