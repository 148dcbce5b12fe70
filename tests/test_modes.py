"""Mode and Outcome serialise as the plain strings files always held; one seed derivation."""

import io
import json
import pickle

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from sos_bench.leaderboard import MODE_COLUMNS as TABLE_MODES
from sos_bench.modes import Mode, Outcome
from sos_bench.seeds import spawn_seeds
from sos_bench.sim import CollisionMode


def test_enums_serialise_as_their_values():
    assert json.dumps({"m": Mode.CS}) == '{"m": "cs"}'
    assert json.dumps({Mode.NCNS: Outcome.SUCCESS}, indent=1) == '{\n "ncns": "success"\n}'
    assert json.dumps([Outcome.COLLISION, Outcome.TIMEOUT]) == '["collision", "timeout"]'
    assert f"{Mode.CNS}-{1:06d}" == "cns-000001" and str(Outcome.SUCCESS) == "success"
    assert {Mode.CS: 1}["cs"] == 1 and {"cs": 1}[Mode.CS] == 1  # same hash as the string
    assert Outcome.SUCCESS == "success" and pickle.loads(pickle.dumps(Mode.CS)) is Mode.CS


def test_parquet_bytes_are_those_of_plain_strings():
    def parquet(values):
        buf = io.BytesIO()
        pq.write_table(pa.table({"mode": pa.array(values, pa.string())}), buf, compression="zstd")
        return buf.getvalue()

    assert parquet(list(Mode)) == parquet(["cs", "cns", "ncns"])


def test_modes_in_table_order_with_their_labels():
    assert Mode.values() == ("cs", "cns", "ncns")
    assert [m.label for m in Mode] == ["C&S", "C&NS", "NC&NS"]
    assert TABLE_MODES == (("cs", "C&S"), ("cns", "C&NS"), ("ncns", "NC&NS"))
    assert Mode.parse("NCNS") is Mode.NCNS and Mode.parse(Mode.CS) is Mode.CS
    assert CollisionMode is Mode
    with pytest.raises(ValueError, match="unknown collision mode 'slide'"):
        Mode.parse("slide")


def test_spawn_seeds_is_the_first_word_of_each_child_shifted():
    expected = [
        int(s.generate_state(1, np.uint64)[0] >> np.uint64(1))
        for s in np.random.SeedSequence(3).spawn(7)
    ]
    assert spawn_seeds(3, 7) == expected
    assert spawn_seeds(np.random.SeedSequence(3), 7) == expected
    assert all(0 <= s < 2**63 for s in expected)
