"""The contact law's fields, one registry (dem.contact.LAW_FIELDS): the materials, the
combined laws, the combination rule, the kernels' law table and params.yaml's dem
section all follow it."""

from dataclasses import fields

import numpy as np
import pytest

from peachcal.dem import kernels
from peachcal.dem.contact import LAW_FIELDS, SERIES_FIELDS, ContactLaw, Material, combine
from peachcal.dem.scene import Scene, Wall
from peachcal.params import DemSection


def test_the_records_hold_the_fields_of_the_registry():
    assert [f.name for f in fields(ContactLaw)] == list(LAW_FIELDS)
    assert {f.name for f in fields(Material)} == {*LAW_FIELDS, "density"}
    assert set(LAW_FIELDS) <= set(DemSection.model_fields)
    assert set(SERIES_FIELDS) < set(LAW_FIELDS)


def test_the_kernels_columns_follow_the_registry():
    for column, name in enumerate(LAW_FIELDS):
        assert getattr(kernels, name.upper()) == column


@pytest.mark.parametrize("name", LAW_FIELDS)
def test_each_field_combines_by_its_rule_and_reaches_the_law_table(name):
    """Two materials that differ only in one field: the contact's value is the two in
    series (mu: the smaller), and it sits in that field's column of the packed table."""
    base = {"kn": 1000.0, "cn": 10.0}
    one, other = Material(**{**base, name: 3.0}), Material(**{**base, name: 6.0})
    law = combine(one, other)
    assert getattr(law, name) == pytest.approx(3.0 if name == "mu" else 2.0)
    scene = Scene(materials=[one, other], positions=[[0, 0, 0.05], [0, 0, 0.2]], radii=0.05,
                  sphere_material=[0, 1], walls=[Wall((0, 0, 0), (0, 0, 1), 0)])
    packed = scene.pack()
    row = packed.laws[packed.law_index[0, 1]]
    assert row[LAW_FIELDS.index(name)] == getattr(law, name)
    np.testing.assert_array_equal(row, [getattr(law, field) for field in LAW_FIELDS])


def test_the_packed_table_is_the_combination_rule_for_every_pair_of_materials():
    """The law table, made for all pairs at once, holds for each pair exactly what
    contact.combine gives it: materials with zero (rigid) and nonzero coefficients."""
    rng = np.random.default_rng(7)
    materials = [Material(**{name: float(rng.choice([0.0, rng.uniform(0.1, 1e4)]))
                             for name in LAW_FIELDS if name not in ("kn", "cn")},
                          kn=float(rng.uniform(1.0, 1e4)), cn=float(rng.uniform(1.0, 1e4)))
                 for _ in range(5)] + [Material(kn=9840.0, mu=0.8)]  # a wood, cn = 0
    scene = Scene(materials=materials, positions=[[0.1 * k, 0, 0.05] for k in range(6)],
                  radii=0.05, sphere_material=np.arange(6), walls=[Wall((0, 0, 0), (0, 0, 1), 0)])
    packed = scene.pack()
    for a, one in enumerate(materials):
        for b, other in enumerate(materials):
            law = combine(one, other)
            np.testing.assert_array_equal(packed.laws[packed.law_index[a, b]],
                                          [getattr(law, name) for name in LAW_FIELDS])
