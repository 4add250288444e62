"""The radio section's impairment fields and ``--set`` overrides: loading, validation, who is told what."""
import subprocess
import sys
from pathlib import Path

import pytest

from world.scenario import BurstSpec, PathLossSpec, Radio, ScenarioError, load_scenario, parse_override

ROOT = Path(__file__).resolve().parents[1]


def test_defaults_are_the_disk_without_impairments():
    r = load_scenario("house").radio
    assert r == Radio(range_m=4.0)
    assert (r.model, r.latency_s, r.jitter_s, r.bandwidth_bps) == ("disk", 0.0, 0.0, 0.0)
    assert r.burst == BurstSpec() and r.burst.bad_fraction == 0.0 and r.pathloss == PathLossSpec()


def test_every_field_loads_from_overrides():
    s = load_scenario("house", overrides=[
        "radio.model=pathloss", "radio.latency_s=0.1", "radio.jitter_s=0.05", "radio.bandwidth_bps=250000",
        "radio.queue_bytes=65536", "radio.burst.bad_fraction=0.2", "radio.burst.mean_bad_s=2",
        "radio.burst.loss_bad=1", "radio.burst.loss_good=0.01", "radio.pathloss.exponent=3",
        "radio.pathloss.wall_loss_db=12", "radio.drop_prob=0.3"])
    r = s.radio
    assert (r.model, r.latency_s, r.jitter_s, r.bandwidth_bps, r.queue_bytes, r.drop_prob) == \
        ("pathloss", 0.1, 0.05, 250000.0, 65536, 0.3)
    assert r.burst == BurstSpec(0.2, 2.0, 1.0, 0.01) and r.pathloss == PathLossSpec(3.0, 12.0)
    assert s.to_dict()["radio"]["burst"]["bad_fraction"] == 0.2
    # the impairments are the world's: the nodes are told the range only
    assert s.public_dict()["radio"] == {"range_m": 4.0}


def test_arguments_win_over_set_and_later_sets_win():
    s = load_scenario("house", range_m=3.0, overrides=["radio.range_m=5", "radio.latency_s=0.2",
                                                       "radio.latency_s=0.3"])
    assert s.radio.range_m == 3.0 and s.radio.latency_s == 0.3
    assert load_scenario("house", overrides=["limits.max_iterations=3"]).limits.max_iterations == 3
    assert load_scenario("house", overrides=["radio.range_m=2.5"]).radio.range_m == 2.5


@pytest.mark.parametrize("item, msg", [
    ("radio.model=wifi", "radio.model (--set): must be one of disk, pathloss, got 'wifi'"),
    ("radio.latency_s=-1", "radio.latency_s (--set): must be a non-negative number, got -1"),
    ("radio.latency_s=abc", "radio.latency_s (--set): must be a non-negative number, got 'abc'"),
    ("radio.jitter_s=0.2", "radio.jitter_s (--set): must not exceed radio.latency_s (0.0), got 0.2"),
    ("radio.bandwidth_bps=-5", "radio.bandwidth_bps (--set): must be a non-negative number"),
    ("radio.queue_bytes=0", "radio.queue_bytes (--set): must be a positive integer, got 0"),
    ("radio.queue_bytes=1.5", "radio.queue_bytes (--set): must be a positive integer, got 1.5"),
    ("radio.burst.bad_fraction=1", "radio.burst.bad_fraction (--set): must be a number in [0, 1), got 1"),
    ("radio.burst.loss_bad=2", "radio.burst.loss_bad (--set): must be a number in [0, 1], got 2"),
    ("radio.burst.mean_bad_s=0", "radio.burst.mean_bad_s (--set): must be a positive number, got 0"),
    ("radio.burst.colour=red", "radio.burst.colour (--set): unknown key (allowed: bad_fraction, loss_bad, loss_good, "
                               "mean_bad_s)"),
    ("radio.burst=3", "radio.burst (--set): must be a mapping, got 3"),
    ("radio.pathloss.exponent=0", "radio.pathloss.exponent (--set): must be a positive number, got 0"),
    ("radio.pathloss.wall_loss_db=-3", "radio.pathloss.wall_loss_db (--set): must be a non-negative number"),
    ("radio.latency=0.1", "radio.latency (--set): unknown key"),
    ("radio.range_m.x=1", "radio.range_m (--set): is not a mapping, so radio.range_m.x cannot be set"),
    ("colour=red", "colour (--set): unknown key"),
    ("radio.latency_s", "--set 'radio.latency_s': expected SECTION.KEY=VALUE"),
    ("radio..latency_s=1", "expected SECTION.KEY=VALUE"),
    ("radio.latency_s=[1", "the value is not valid YAML"),
])
def test_bad_overrides_name_the_field(item, msg):
    with pytest.raises(ScenarioError) as e:
        load_scenario("house", overrides=[item])
    assert msg in str(e.value)
    assert "scenario house.yaml" in str(e.value) or str(e.value).startswith("--set")


@pytest.mark.parametrize("items, where, msg", [
    (["radio.burst.bad_fraction=0.2", "radio.burst.mean_bad_s=0.05"], "radio.burst.mean_bad_s",
     "must be at least one tick (0.1 s), got 0.05"),
    (["radio.burst.bad_fraction=0.95", "radio.burst.mean_bad_s=0.1"], "radio.burst.bad_fraction",
     "would need good periods shorter than a tick"),
    (["radio.model=pathloss", "radio.occlusion=true"], "radio.occlusion", "must be false with radio.model pathloss"),
])
def test_fields_that_must_agree(items, where, msg):
    with pytest.raises(ScenarioError) as e:
        load_scenario("house", overrides=items)
    assert f"{where} (--set): " in str(e.value) and msg in str(e.value)


def test_radio_fields_in_a_file_are_validated_as_in_an_override(tmp_path):
    text = (ROOT / "scenarios" / "house.yaml").read_text().replace(
        "radio: {range_m: 4.0, occlusion: false, drop_prob: 0.0}",
        "radio: {range_m: 4.0, latency_s: 0.1, burst: {bad_fraction: 0.2, loss_bad: 1.5}}")
    text = text.replace("map: house_map.yaml", f"map: {ROOT / 'scenarios' / 'house_map.yaml'}")
    (tmp_path / "h.yaml").write_text(text)
    with pytest.raises(ScenarioError, match=r"scenario h\.yaml: radio\.burst\.loss_bad: must be a number in \[0, 1\]"):
        load_scenario(str(tmp_path / "h.yaml"))
    ok = load_scenario(str(tmp_path / "h.yaml"), overrides=["radio.burst.loss_bad=0.5"])
    assert ok.radio.latency_s == 0.1 and ok.radio.burst == BurstSpec(bad_fraction=0.2, loss_bad=0.5)


def test_parse_override_reads_yaml_values():
    assert parse_override("radio.occlusion=true") == (("radio", "occlusion"), True)
    assert parse_override("radio.model=pathloss") == (("radio", "model"), "pathloss")
    assert parse_override(" source = [1, 2] ") == (("source",), [1, 2])
    assert parse_override("radio.latency_s=") == (("radio", "latency_s"), None)


def _cli(*args, module="relaymap.cli"):
    return subprocess.run([sys.executable, "-m", module, *args], cwd=ROOT, capture_output=True, text=True, timeout=60)


@pytest.mark.parametrize("args", [
    ["run", "--set", "radio.latency_s=soon"],
    ["sweep", "--set", "radio.latency_s=soon"],
    ["inprocess", "--set", "radio.latency_s=soon"],
])
def test_relaymap_set_errors_name_the_field(args):
    p = _cli(*args)
    assert p.returncode == 2, p.stderr
    assert "radio.latency_s (--set): must be a non-negative number, got 'soon'" in p.stderr


def test_world_set_errors_name_the_field():
    p = _cli("--no-auth", "--set", "radio.model=wifi", module="world")
    assert p.returncode == 2 and "radio.model (--set): must be one of disk, pathloss" in p.stderr
