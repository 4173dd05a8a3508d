"""The robot model from Python: FK against the Jacobian by finite differences, IK round trips,
IkError on an unreachable pose, and URDF loading."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import copa

ROOT = Path(__file__).resolve().parents[2]
PANDA_URDF = ROOT / "fixtures" / "robots" / "panda" / "panda.urdf"
READY = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])


def rotation_vector(r: np.ndarray) -> np.ndarray:
    """log of a rotation matrix (small angles are enough here)."""
    angle = np.arccos(np.clip((np.trace(r) - 1.0) / 2.0, -1.0, 1.0))
    w = np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]]) / 2.0
    return w if angle < 1e-12 else w * angle / np.sin(angle)


def test_the_panda_chain() -> None:
    panda = copa.Robot.panda()
    assert panda.dof == 7 and panda.joint_names == [f"panda_joint{i}" for i in range(1, 8)]
    assert (panda.base, panda.tip) == ("panda_link0", "panda_hand_tcp")
    assert np.all(panda.lower < panda.upper)
    np.testing.assert_allclose(panda.lower[3], -3.0718, atol=1e-3)


def test_the_jacobian_is_the_derivative_of_fk() -> None:
    panda = copa.Robot.panda()
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = rng.uniform(panda.lower, panda.upper)
        t = panda.fk(q)
        j = panda.jacobian(q)
        assert j.shape == (6, 7)
        h = 1e-6
        for i in range(7):
            dq = np.zeros(7)
            dq[i] = h
            t2 = panda.fk(q + dq)
            # Rows (omega, v): the rotation of T(q + dq) T(q)^-1 and the tip's displacement.
            omega = rotation_vector(t2[:3, :3] @ t[:3, :3].T) / h
            v = (t2[:3, 3] - t[:3, 3]) / h
            np.testing.assert_allclose(j[:3, i], omega, atol=1e-5)
            np.testing.assert_allclose(j[3:, i], v, atol=1e-5)


def test_fk_of_another_link() -> None:
    panda = copa.Robot.panda()
    hand = panda.fk(READY, link="panda_hand")
    tcp = panda.fk(READY)
    # The TCP sits 10.34 cm along the hand's z axis.
    np.testing.assert_allclose(tcp[:3, 3] - hand[:3, 3], 0.1034 * hand[:3, 2], atol=1e-6)
    with pytest.raises(copa.RobotError):
        panda.fk(READY, link="no_such_link")
    with pytest.raises(copa.RobotError, match="7"):
        panda.fk(READY[:3])


def test_ik_round_trip() -> None:
    panda = copa.Robot.panda()
    rng = np.random.default_rng(11)
    for _ in range(5):
        q = rng.uniform(panda.lower, panda.upper)
        target = panda.fk(q)
        sol, report = panda.ik(target, seed=READY, max_tries=500)
        assert sol.shape == (7,)
        assert report["position_error"] <= 1e-5 and report["rotation_error"] <= 1e-5
        np.testing.assert_allclose(panda.fk(sol), target, atol=1e-4)
        assert np.all(sol >= panda.lower - 1e-12) and np.all(sol <= panda.upper + 1e-12)


def test_an_unreachable_pose_raises_ik_error_with_the_residual() -> None:
    panda = copa.Robot.panda()
    target = np.eye(4)
    target[:3, 3] = [2.0, 0.0, 0.5]  # two metres out: the Panda reaches about 0.85 m
    with pytest.raises(copa.IkError) as e:
        panda.ik(target, max_tries=20)
    assert e.value.position_error > 0.9
    assert e.value.tries == 20
    assert len(e.value.q) == 7
    assert isinstance(e.value, copa.CopaError)
    assert "tries" in str(e.value)


def test_from_urdf_and_bad_input(tmp_path: Path) -> None:
    arm = copa.Robot.from_urdf(str(PANDA_URDF), "panda_link0", "panda_link4")
    assert arm.dof == 4
    full = copa.Robot.panda()
    np.testing.assert_allclose(arm.fk(READY[:4]), full.fk(READY, link="panda_link4"), atol=1e-12)
    with pytest.raises(copa.RobotError, match="no_such"):
        copa.Robot.from_urdf(str(PANDA_URDF), "panda_link0", "no_such")
    broken = tmp_path / "broken.urdf"
    broken.write_text("<robot name='x'><link name='a'/><joint name='j' type='revolute'>")
    with pytest.raises(copa.RobotError):
        copa.Robot.from_urdf(str(broken), "a", "b")
    with pytest.raises(copa.GeometryError, match="rotation"):
        full.ik(np.diag([2.0, 1.0, 1.0, 1.0]))
