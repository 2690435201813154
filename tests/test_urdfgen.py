"""Tests of ``pdpso.model.planar``: the builder regenerates the committed paper arm and
generalises."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import pdpso
from pdpso import Arm, ConfigError

G0 = 9.81


def _model(path) -> pin.Model:
    return pin.buildModelFromUrdf(str(path))


@pytest.fixture(scope="module")
def regenerated(tmp_path_factory):
    path = tmp_path_factory.mktemp("regen") / "two_link_arm.urdf"
    pdpso.model.planar_arm([1, 1], [1, 1], name="two_link_arm").write_xml_file(str(path))
    return path


def test_committed_urdf_is_the_packaged_file(repo_root):
    link = repo_root / "urdf" / "two_link_arm.urdf"
    target = repo_root / "pdpso" / "data" / "two_link_arm.urdf"
    assert link.resolve() == target.resolve()
    assert link.read_bytes() == target.read_bytes()


def test_regenerated_model_equals_committed(regenerated, repo_root, rng):
    new = _model(regenerated)
    old = _model(repo_root / "urdf" / "two_link_arm.urdf")
    assert new.name == old.name == "two_link_arm"
    assert (new.nq, new.nv, new.njoints, new.nframes) == (old.nq, old.nv, old.njoints, old.nframes)
    assert list(new.names) == list(old.names)
    assert [f.name for f in new.frames] == [f.name for f in old.frames]
    for j in range(new.njoints):
        a, b = new.inertias[j], old.inertias[j]
        assert a.mass == pytest.approx(b.mass, abs=1e-12)
        np.testing.assert_allclose(a.lever, b.lever, atol=1e-12)
        np.testing.assert_allclose(a.inertia, b.inertia, atol=1e-12)
        np.testing.assert_allclose(
            new.jointPlacements[j].homogeneous, old.jointPlacements[j].homogeneous, atol=1e-12
        )
    for fa, fb in zip(new.frames, old.frames, strict=True):
        assert fa.parentJoint == fb.parentJoint
        np.testing.assert_allclose(fa.placement.homogeneous, fb.placement.homogeneous, atol=1e-12)
    for attr in ("lowerPositionLimit", "upperPositionLimit", "effortLimit", "velocityLimit"):
        np.testing.assert_allclose(getattr(new, attr), getattr(old, attr), err_msg=attr)
    dn, do = new.createData(), old.createData()
    for q in rng.uniform(-np.pi, np.pi, (20, 2)):
        np.testing.assert_allclose(pin.crba(new, dn, q), pin.crba(old, do, q), atol=1e-12)
        np.testing.assert_allclose(
            pin.computeGeneralizedGravity(new, dn, q),
            pin.computeGeneralizedGravity(old, do, q),
            atol=1e-12,
        )


def test_paper_masses_and_lengths_in_committed_model(repo_root):
    """Point masses of 1 kg, 1 m out along each link, no rotational inertia."""
    model = _model(repo_root / "urdf" / "two_link_arm.urdf")
    for j in (1, 2):
        assert model.inertias[j].mass == pytest.approx(1.0)
        np.testing.assert_allclose(model.inertias[j].lever, [1.0, 0.0, 0.0])
        np.testing.assert_allclose(model.inertias[j].inertia, np.zeros((3, 3)), atol=1e-15)
    np.testing.assert_allclose(model.jointPlacements[2].translation, [1.0, 0.0, 0.0])


def test_builder_options_reach_the_model(tmp_path):
    path = pdpso.model.write_planar_arm(
        tmp_path / "opts.urdf",
        [1.0, 2.0],
        [0.5, 0.25],
        effort_limit=[30.0, 7.0],
        velocity_limit=3.0,
        position_limit=1.5,
        name="opts",
    )
    assert path == tmp_path / "opts.urdf"
    arm = Arm.from_urdf(path)
    assert arm.name == "opts"
    np.testing.assert_allclose(arm.effort_limits, [30.0, 7.0])
    np.testing.assert_allclose(arm.velocity_limits, [3.0, 3.0])
    lo, hi = arm.position_limits
    np.testing.assert_allclose(hi, [1.5, 1.5])
    np.testing.assert_allclose(lo, [-1.5, -1.5])


def _chain_gravity(q, m, a):
    """G of a planar point-mass chain: G_i = g Σ_{k>=i} m_k Σ_{j=i..k} a_j cos(θ_1 + … + θ_j)."""
    phi = np.cumsum(q)
    n = q.size
    return np.array(
        [
            G0
            * sum(m[k] * sum(a[j] * np.cos(phi[j]) for j in range(i, k + 1)) for k in range(i, n))
            for i in range(n)
        ]
    )


def _chain_mass_matrix(q, m, a):
    """M = Σ_k m_k J_kᵀ J_k with J_k the planar Jacobian of tip k."""
    phi = np.cumsum(q)
    n = q.size
    out = np.zeros((n, n))
    for k in range(n):
        jac = np.zeros((2, n))
        for i in range(k + 1):
            jac[0, i] = -sum(a[j] * np.sin(phi[j]) for j in range(i, k + 1))
            jac[1, i] = sum(a[j] * np.cos(phi[j]) for j in range(i, k + 1))
        out += m[k] * jac.T @ jac
    return out


def test_three_link_arm_matches_point_mass_chain(tmp_path, rng):
    m, a = np.array([1.5, 0.8, 0.3]), np.array([0.9, 0.6, 0.4])
    arm = Arm.from_urdf(pdpso.model.write_planar_arm(tmp_path / "three.urdf", m, a))
    assert arm.nq == 3
    assert arm.joint_names == ["joint1", "joint2", "joint3"]
    for q in rng.uniform(-np.pi, np.pi, (10, 3)):
        np.testing.assert_allclose(arm.gravity(q), _chain_gravity(q, m, a), atol=1e-9)
        np.testing.assert_allclose(arm.mass_matrix(q), _chain_mass_matrix(q, m, a), atol=1e-9)


@pytest.mark.parametrize(
    ("masses", "lengths", "kwargs", "name"),
    [
        ([1.0, -1.0], [1.0, 1.0], {}, "masses"),
        ([1.0, 1.0], [1.0, 0.0], {}, "lengths"),
        ([1.0, 1.0], [1.0, 1.0, 1.0], {}, "lengths"),
        ([1.0, float("nan")], [1.0, 1.0], {}, "masses"),
        ([1.0, 1.0], [1.0, 1.0], {"effort_limit": [1.0, 2.0, 3.0]}, "effort_limit"),
        ([1.0, 1.0], [1.0, 1.0], {"velocity_limit": 0.0}, "velocity_limit"),
        ([1.0, 1.0], [1.0, 1.0], {"position_limit": -1.0}, "position_limit"),
    ],
)
def test_builder_rejects_bad_inputs(masses, lengths, kwargs, name):
    with pytest.raises(ConfigError) as info:
        pdpso.model.planar_arm(masses, lengths, **kwargs)
    assert isinstance(info.value, ValueError)
    assert info.value.name == name
    assert str(info.value).startswith(name)
