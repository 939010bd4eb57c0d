"""The family of cylinders: seeded, within bounds, and each property moves what it names."""
import json

import pytest

from grindfmu.build_tools.cosim.parameters import read_plant_params
from grindfmu.build_tools.cosim.variants import PROPERTIES, plant_variant, plant_variants, scaled_plant
from grindfmu.build_tools.errors import DataError
from grindfmu.fmu_src.plant.model import PlantParams
from grindfmu.fmu_src.registry import MODELS


def plant_params(values):
    """The plant's parameters with ``values`` over its start values, checked (the registry's one path)."""
    return MODELS["plant"].params(values)[0]


def test_the_same_seed_gives_the_same_plant_and_another_seed_another():
    assert plant_variant(3) == plant_variant(3)
    assert plant_variant(3) != plant_variant(4)
    assert plant_variants(3, seed=5) == [plant_variant(5), plant_variant(6), plant_variant(7)]


def test_every_factor_stays_within_the_spread_and_every_variant_is_a_valid_plant():
    base = PlantParams()
    for overrides in plant_variants(20, spread=0.3):
        params = plant_params(overrides)
        for name in ("area", "f_0", "tau_fill", "tau_exh", "f_c0", "mu_c", "m_l"):
            assert 0.7 - 1e-12 <= getattr(params, name) / getattr(base, name) <= 1.3 + 1e-12
        omega = (params.c / base.c) ** 0.5
        assert 0.7 - 1e-12 <= omega <= 1.3 + 1e-12
        assert params.b / params.c ** 0.5 == pytest.approx(base.b / base.c ** 0.5)  # damping ratio kept
        assert 0.7 - 1e-12 <= params.valve_gain / base.valve_gain <= 1.3 + 1e-12


def test_the_valve_frequency_keeps_the_static_gain_and_the_gain_keeps_the_frequency():
    fast = plant_params(scaled_plant({"valve_omega": 1.2}))
    assert fast.c == pytest.approx(1600.0 * 1.44)
    assert fast.b == pytest.approx(64.0 * 1.2)
    assert fast.valve_gain == pytest.approx(0.6)
    strong = plant_params(scaled_plant({"valve_gain": 0.8}))
    assert strong.c == 1600.0 and strong.valve_gain == pytest.approx(0.48)


def test_a_subset_of_properties_leaves_the_others_at_their_defaults_and_keeps_the_drawn_factors():
    full = plant_variant(7)
    valve = plant_variant(7, properties=("valve_omega",))
    assert set(valve) == {"a", "b", "c"}
    assert valve == {k: full[k] for k in ("b", "c")} | {"a": valve["a"]}
    assert plant_variant(1, spread=0.0) == {}
    with pytest.raises(ValueError, match="spread"):
        plant_variant(1, spread=1.0)
    with pytest.raises(ValueError, match="unknown plant properties nozzle"):
        scaled_plant({"nozzle": 2.0})
    assert len(PROPERTIES) == 8


def test_a_plant_params_file_is_checked_by_name_and_bounds(tmp_path):
    good = tmp_path / "good.json"
    good.write_text(json.dumps(plant_variant(2)))
    assert read_plant_params(good) == plant_variant(2)
    for text, message in (('{"bore": 1.0}', "PneumaticPlant has no parameter bore"),
                          ('{"area": -1.0}', "area = -1.0 is below its minimum"),
                          ('{"area": "big"}', "is not a finite number"),
                          ('[1, 2]', "expected a JSON object"),
                          ('{"area": ', "not JSON")):
        bad = tmp_path / "bad.json"
        bad.write_text(text)
        with pytest.raises(DataError, match=message):
            read_plant_params(bad)
    with pytest.raises(DataError, match="No such file"):
        read_plant_params(tmp_path / "missing.json")
