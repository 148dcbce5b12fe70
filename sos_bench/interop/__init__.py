"""Interoperability with other benchmarks' episode formats (habitat-lab PointNav: habitat/)."""

from sos_bench.interop.habitat import (DROP_RULES, FLAG_RULES, ExportReport, ImportReport,
                                       export_habitat, habitat_rotation_to_yaw, habitat_to_z_up,
                                       import_habitat, yaw_to_habitat_rotation, z_up_to_habitat)

__all__ = [
    "DROP_RULES", "FLAG_RULES", "ExportReport", "ImportReport", "export_habitat",
    "habitat_rotation_to_yaw", "habitat_to_z_up", "import_habitat", "yaw_to_habitat_rotation",
    "z_up_to_habitat",
]
