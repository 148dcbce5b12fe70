"""Which learned weights the wheel ships, and the superseded aliases outside the clone."""

from __future__ import annotations

from pathlib import Path

import pytest
import tomllib

from sos_bench.baselines import learned
from sos_bench.episodes.io import file_sha256
from sos_bench.errors import PolicyError
from sos_bench.policies import LEARNED_ALIASES, load_policy

REPO = Path(__file__).resolve().parents[1]
FILES = (".pt", "-config.json", "-learning_curve.csv")


def test_the_package_data_ships_the_weights_of_in_the_wheel_only():
    config = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]
    # only the listed files: not also what a stale egg-info's SOURCES.txt names
    assert config["include-package-data"] is False
    shipped = {p for p in config["package-data"]["sos_bench"] if p.startswith("baselines/weights/")}
    assert shipped == {f"baselines/weights/{a}{end}" for a in learned.IN_THE_WHEEL for end in FILES}
    assert set(learned.IN_THE_WHEEL) == {"sos", "sos-v1", "ddppo"} < set(LEARNED_ALIASES)
    for alias in LEARNED_ALIASES:  # the clone has every alias's files
        for end in FILES:
            assert (learned.WEIGHTS_DIR / f"{alias}{end}").is_file(), (alias, end)
    # the digests of the ones outside the wheel are theirs
    outside = {f"{a}.pt" for a in LEARNED_ALIASES if a not in learned.IN_THE_WHEEL}
    assert set(learned.SUPERSEDED_SHA256) == outside
    for file, digest in learned.SUPERSEDED_SHA256.items():
        assert file_sha256(learned.WEIGHTS_DIR / file) == digest, file


def test_a_superseded_alias_without_its_weights_says_in_one_line_where_they_are(
    tmp_path, monkeypatch
):
    clone = learned.WEIGHTS_DIR
    monkeypatch.setattr(learned, "WEIGHTS_DIR", tmp_path)  # as in a wheel: no sos-v2.pt
    with pytest.raises(PolicyError) as err:
        load_policy("sos-v2")
    message = str(err.value)
    assert "\n" not in message
    assert "sos-v2.pt are not in this installation" in message
    assert "ships those of sos, sos-v1 and ddppo only" in message
    assert "--policy sos-v2 --policy-arg weights=PATH/TO/sos-v2.pt" in message
    # by path it loads, with its run's config beside it, named as its own weights (its row
    # reads as in the clone), while other weights under its alias are labelled custom
    loaded = load_policy("sos-v2", {"weights": str(clone / "sos-v2.pt")})
    assert loaded.policy.weights_path == clone / "sos-v2.pt"
    assert loaded.training is not None and "800,000 steps" in loaded.training
    assert loaded.name == learned.SosV2Policy.name
    other = load_policy("sos-v2", {"weights": str(clone / "ddppo-v2.pt")})
    assert other.name.startswith(f"{learned.SosV2Policy.name} (custom weights ")
