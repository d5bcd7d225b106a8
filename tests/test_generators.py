"""Generators: determinism (pinned values catch a change of RNG stream), parameter validation, the paper's
incident construction (rewards are cluster sizes), and set writing."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

import mssbcr
from mssbcr import InvalidParameterError
from mssbcr.generators import (
    cities,
    generate,
    incident_clusters,
    incidents,
    normalised_points,
    uniform,
    write_set,
)

LA_POINTS = 27_760  # instances/cities/README.md


# ------------------------------------------------------------------------------------------ uniform
def test_uniform_same_seed_same_instance_other_seed_other_instance():
    assert uniform(3, 20, seed=7) == uniform(3, 20, seed=7)
    assert uniform(3, 20, seed=7) != uniform(3, 20, seed=8)


def test_uniform_pinned_values():
    # numpy PCG64 stream: points, permutation, rewards, budgets. A change here changes every shipped set.
    inst = uniform(2, 5, seed=0)
    assert inst.depots.tolist() == [
        [0.6066357757671799, 0.7294965609839984],
        [0.6369616873214543, 0.2697867137638703],
    ]
    assert inst.nodes[0].tolist() == [0.8158535541215322, 0.002738500170148095]
    assert inst.rewards.tolist() == [
        0.42268722119765845,
        0.028319671145462966,
        0.12428327649956394,
        0.6706244146936303,
        0.6471895115742501,
    ]
    assert inst.budgets.tolist() == [1.2307702229625077, 0.7673551085237669]
    assert inst.name == "uniform_M2_N5_s0"


def test_uniform_distribution_shape():
    inst = uniform(4, 50, seed=1, reward_range=(2.0, 3.0), budget_range=(0.5, 0.75), name="u")
    assert (inst.num_agents, inst.num_depots, inst.num_nodes, inst.name) == (4, 4, 50, "u")
    assert inst.starts.tolist() == inst.ends.tolist() == [0, 1, 2, 3]
    assert ((inst.rewards >= 2.0) & (inst.rewards <= 3.0)).all()
    assert ((inst.budgets >= 0.5) & (inst.budgets <= 0.75)).all()
    coords = inst.coords
    assert ((coords >= 0) & (coords < 1)).all()
    assert len({tuple(c) for c in coords.tolist()}) == 54  # depots are some of the M + N points
    assert uniform(1, 0, seed=0).num_nodes == 0


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        # at least one agent, an integer
        (dict(num_agents=0, num_nodes=5), "num_agents must be an integer >= 1, got 0"),
        (dict(num_agents=1.5, num_nodes=5), "num_agents must be an integer >= 1, got 1.5"),
        (dict(num_agents=True, num_nodes=5), "num_agents must be an integer >= 1, got True"),
        # no negative node count
        (dict(num_agents=2, num_nodes=-1), "num_nodes must be an integer >= 0, got -1"),
        # the seed is a non-negative integer
        (dict(num_agents=2, num_nodes=5, seed=-1), "seed must be an integer >= 0, got -1"),
        (dict(num_agents=2, num_nodes=5, seed="0"), "seed must be an integer >= 0, got '0'"),
        # ranges are ordered, finite, non-negative pairs
        (
            dict(num_agents=2, num_nodes=5, reward_range=(1.0, 0.0)),
            "reward_range must satisfy 0 <= low <= high",
        ),
        (
            dict(num_agents=2, num_nodes=5, reward_range=(-1.0, 1.0)),
            "reward_range must satisfy 0 <= low <= high",
        ),
        (dict(num_agents=2, num_nodes=5, budget_range=(0.0, math.inf)), "budget_range must satisfy 0 <= low"),
        (
            dict(num_agents=2, num_nodes=5, budget_range=(1.0,)),
            "budget_range must be a pair (low, high) of numbers",
        ),
        (
            dict(num_agents=2, num_nodes=5, budget_range="ab"),
            "budget_range must be a pair (low, high) of numbers",
        ),
        # refused at once, not after minutes of drawing points and running out of memory
        (dict(num_agents=2, num_nodes=10**8), "num_nodes must be at most 100,000 (a dense distance matrix)"),
        (dict(num_agents=10**8, num_nodes=5), "num_agents must be at most 100,000"),
    ],
)
def test_uniform_parameter_validation(kwargs, message):
    with pytest.raises(InvalidParameterError, match=re.escape(message)):
        uniform(**kwargs)


# ---------------------------------------------------------------------------------------- incidents
def test_cities_are_the_shipped_ones():
    assert cities() == ("denver", "los_angeles", "seattle", "toronto")


def test_normalised_points_keep_the_aspect_ratio():
    from mssbcr.datasets import city_points

    xy = normalised_points("los_angeles")
    latlon = city_points("los_angeles")
    assert xy.shape == (LA_POINTS, 2)
    assert xy.min(axis=0).tolist() == [0.0, 0.0] and xy.max() == 1.0
    lat, lon = latlon[:, 0], latlon[:, 1]
    width = np.ptp(lon) * math.cos(math.radians(lat.mean()))
    assert xy[:, 0].max() / xy[:, 1].max() == pytest.approx(width / np.ptp(lat), rel=1e-12)
    assert xy[:, 1].max() == 1.0  # Los Angeles is taller than wide once projected


def test_incidents_pinned_values():
    inst = incidents("los_angeles", 2, 8, seed=3, max_points=2000)
    assert inst.name == "los_angeles_M2_N8_s3_p2000"
    # cluster sizes are integers, exact whatever the BLAS; budgets come from the seeded stream
    assert inst.rewards.tolist() == [234.0, 139.0, 291.0, 41.0, 396.0, 89.0, 48.0, 125.0]
    assert inst.budgets.tolist() == [1.4735733858277995, 0.7947464224687759]
    np.testing.assert_allclose(
        inst.depots,
        [[0.5545999981756322, 0.5645634786184457], [0.13465775858062812, 0.8061641929037978]],
        rtol=1e-9,
    )
    assert inst == incidents("los_angeles", 2, 8, seed=3, max_points=2000)
    assert inst != incidents("los_angeles", 2, 8, seed=4, max_points=2000)


def test_incidents_rewards_are_cluster_sizes_of_the_points_used():
    centres, sizes = incident_clusters("los_angeles", 10, seed=3, max_points=2000)
    assert sizes.sum() == 2000 and (sizes > 0).all()
    inst = incidents("los_angeles", 2, 8, seed=3, max_points=2000)
    # the N node rewards plus the M depot clusters are exactly all the clusters
    depot_sizes = [int(sizes[np.flatnonzero((centres == d).all(axis=1))[0]]) for d in inst.depots]
    assert sorted([*inst.rewards.astype(int).tolist(), *depot_sizes]) == sorted(sizes.tolist())
    assert inst.rewards.sum() + sum(depot_sizes) == 2000
    assert ((inst.coords >= 0) & (inst.coords <= 1)).all()


def test_incidents_on_all_points_by_default():
    _, sizes = incident_clusters("los_angeles", 6, seed=0)
    assert sizes.sum() == LA_POINTS
    inst = incidents("los_angeles", 2, 4, seed=0)
    assert inst.name == "los_angeles_M2_N4_s0"
    assert inst.rewards.sum() < LA_POINTS  # the depot clusters' incidents are not rewards
    # a max_points at or above the city's size takes no subsample: same instance, same name
    assert incidents("los_angeles", 2, 4, seed=0, max_points=LA_POINTS) == inst


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        # a city that is not shipped
        (
            dict(city="atlantis", num_agents=2, num_nodes=5),
            "city must be one of denver, los_angeles, seattle, toronto",
        ),
        # the usual counts, seed and budget range
        (dict(city="los_angeles", num_agents=0, num_nodes=5), "num_agents must be an integer >= 1, got 0"),
        (
            dict(city="los_angeles", num_agents=2, num_nodes=5, seed=-2),
            "seed must be an integer >= 0, got -2",
        ),
        (
            dict(city="los_angeles", num_agents=2, num_nodes=5, budget_range=(2, 1)),
            "budget_range must satisfy 0 <= low <= high",
        ),
        # max_points is a positive integer ...
        (
            dict(city="los_angeles", num_agents=2, num_nodes=5, max_points=0),
            "max_points must be an integer >= 1",
        ),
        # ... and must leave at least M + N distinct points to cluster
        (
            dict(city="los_angeles", num_agents=2, num_nodes=20, max_points=10),
            "num_agents + num_nodes = 22 clusters need at least 22 distinct points, but los_angeles with "
            "max_points = 10 has 10",
        ),
    ],
)
def test_incidents_parameter_validation(kwargs, message):
    with pytest.raises(InvalidParameterError, match=re.escape(message)):
        incidents(**kwargs)


# --------------------------------------------------------------------------------------------- sets
@pytest.mark.filterwarnings("ignore::mssbcr.InstanceWarning")  # reading back re-runs the diagnostics
def test_write_set_names_and_contents(tmp_path):
    paths = write_set(tmp_path, "uniform", [(2, 5), (3, 4)], count=2, seed=10)
    assert [p.name for p in paths] == [
        "uniform_M2_N5_s10.json",
        "uniform_M2_N5_s11.json",
        "uniform_M3_N4_s10.json",
        "uniform_M3_N4_s11.json",
    ]
    for p in paths:
        inst = mssbcr.read_instance(p)
        m, n, s = (int(t[1:]) for t in p.stem.split("_")[1:])
        assert inst == uniform(m, n, seed=s)
    first = [p.read_bytes() for p in paths]
    assert [p.read_bytes() for p in write_set(tmp_path, "uniform", [(2, 5), (3, 4)], 2, 10)] == first


def test_write_set_city(tmp_path):
    (path,) = write_set(tmp_path, "los_angeles", [(2, 6)], count=1, seed=1, max_points=1500)
    assert path.name == "los_angeles_M2_N6_s1_p1500.json"
    assert mssbcr.read_instance(path) == incidents("los_angeles", 2, 6, seed=1, max_points=1500)
    assert generate("los_angeles", 2, 6, 1, max_points=1500) == mssbcr.read_instance(path)


@pytest.mark.parametrize(
    ("args", "kwargs", "message"),
    [
        # an unknown kind
        (("nowhere", [(2, 5)], 1), {}, "kind must be 'uniform' or a city"),
        # a size that is not a pair, or not valid counts
        (("uniform", [(2, 5, 1)], 1), {}, "sizes[0] must be a pair (num_agents, num_nodes), got (2, 5, 1)"),
        (("uniform", [(2, 5), (0, 5)], 1), {}, "sizes[1] num_agents must be an integer >= 1, got 0"),
        (("uniform", [], 1), {}, "sizes must hold at least one (num_agents, num_nodes) pair, got none"),
        # at least one instance per size
        (("uniform", [(2, 5)], 0), {}, "count must be an integer >= 1, got 0"),
        # seeds and options
        (("uniform", [(2, 5)], 1, -1), {}, "seed must be an integer >= 0, got -1"),
        (("uniform", [(2, 5)], 1), {"max_points": 100}, "max_points applies to city instances only"),
        (("uniform", [(2, 5)], 1), {"budget_range": (3, 1)}, "budget_range must satisfy 0 <= low <= high"),
    ],
)
def test_write_set_validates_before_writing(args, kwargs, message, tmp_path):
    with pytest.raises(InvalidParameterError, match=re.escape(message)):
        write_set(tmp_path / "out", *args, **kwargs)
    assert not (tmp_path / "out").exists()


@pytest.mark.filterwarnings("ignore::mssbcr.InstanceWarning")  # reading back re-runs the diagnostics
def test_shipped_examples_are_what_make_py_builds(tmp_path):
    import importlib.util

    examples = Path(__file__).resolve().parent.parent / "instances" / "examples"
    spec = importlib.util.spec_from_file_location("examples_make", examples / "make.py")
    make = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(make)
    built = make.main(tmp_path)
    assert sorted(p.name for p in built) == sorted(p.name for p in examples.glob("*.json"))
    assert len(built) == 12
    for p in built:
        new, old = mssbcr.read_instance(p), mssbcr.read_instance(examples / p.name)
        assert new.name == old.name and np.array_equal(new.rewards, old.rewards), p.name
        assert np.array_equal(new.budgets, old.budgets) and np.array_equal(new.starts, old.starts)
        # K-Means centres may differ in the last bits under another BLAS build; everything else is exact
        np.testing.assert_allclose(new.coords, old.coords, rtol=1e-9, atol=1e-12)
