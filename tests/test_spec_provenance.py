"""docs/spec.md section 2.1 says where every constant comes from; these are the ones a new field
would most likely be added without."""

import dataclasses
import re
from pathlib import Path

from sos_bench.episodes.sampling import SamplingParameters
from sos_bench.spec import Spec

SPEC = Path(__file__).resolve().parents[1] / "docs" / "spec.md"


def provenance_rows() -> list[str]:
    text = SPEC.read_text()
    section = text.split("### 2.1 Where every constant comes from", 1)[1].split("\n## ", 1)[0]
    return [line for line in section.splitlines() if line.startswith("| `")]


def test_every_spec_and_sampling_field_has_a_provenance_row():
    named = {
        name for row in provenance_rows() for name in re.findall(r"`(\w+)`", row.split("|")[1])
    }
    fields = [f.name for f in dataclasses.fields(Spec) if f.name != "version"]
    fields += [f.name for f in dataclasses.fields(SamplingParameters)]
    assert sorted(set(fields) - named) == []


def test_the_sensor_range_is_not_said_to_come_from_the_paper():
    (row,) = [r for r in provenance_rows() if "`sensor_range`" in r.split("|")[1]]
    assert "our choice" in row and "gives no value" in row
    assert "follows the paper" not in SPEC.read_text()
