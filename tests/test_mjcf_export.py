"""ExportMjcf: the MuJoCo copy of a Drake plant has the same kinematics, joints and limits."""

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import (
    FrameIndex,
    JointIndex,
    PrismaticJoint,
    RevoluteJoint,
    SpatialInertia,
    UnitInertia,
    WeldJoint,
)

from vf_drake.bench.mjcf_export import ExportMjcf
from vf_drake.cli import DIAGRAMS_DIR
from vf_drake.diagram import MakeControlModel
from vf_drake.errors import ModelError
from vf_drake.scenario import LoadScenario

mujoco = pytest.importorskip("mujoco")


def _scenario_plant(name):
    return MakeControlModel(LoadScenario(DIAGRAMS_DIR / f"{name}.yaml")).plant


def _random_q(plant, rng):
    lo = np.maximum(plant.GetPositionLowerLimits(), -3.0)
    hi = np.minimum(plant.GetPositionUpperLimits(), 3.0)
    return rng.uniform(lo, hi)


def _worst_site_error(plant, export, q_samples):
    """Largest |Δp| (m) and |ΔR| over every exported site at every q."""
    model = mujoco.MjModel.from_xml_string(export.xml)
    data = mujoco.MjData(model)
    context = plant.CreateDefaultContext()
    frames = {
        plant.get_frame(FrameIndex(i)).name(): plant.get_frame(FrameIndex(i))
        for i in range(plant.num_frames())
    }
    worst_p, worst_R = 0.0, 0.0
    for q in q_samples:
        plant.SetPositions(context, q)
        data.qpos[:] = export.to_mujoco(q)
        mujoco.mj_kinematics(model, data)
        for frame_name, site in export.site_names.items():
            X_WF = frames[frame_name].CalcPoseInWorld(context)
            sid = model.site(site).id
            worst_p = max(worst_p, np.max(np.abs(data.site_xpos[sid] - X_WF.translation())))
            R = data.site_xmat[sid].reshape(3, 3)
            worst_R = max(worst_R, np.max(np.abs(R - X_WF.rotation().matrix())))
    return worst_p, worst_R


@pytest.mark.parametrize(
    "scenario, site",
    [
        ("virtual_rcm", "tool_tip"),
        ("suturing", "needle_tip"),
        ("virtual_rcm_serial_arm", "tool_tip"),
    ],
)
def test_sites_match_drake_at_random_q(scenario, site):
    plant = _scenario_plant(scenario)
    export = ExportMjcf(plant)
    assert site in export.site_names
    rng = np.random.default_rng(1)
    worst_p, worst_R = _worst_site_error(plant, export, [_random_q(plant, rng) for _ in range(25)])
    assert worst_p < 1e-9
    assert worst_R < 1e-9


def test_mixed_arm_with_rotated_joint_frames(arm):
    export = ExportMjcf(arm)
    rng = np.random.default_rng(2)
    worst_p, worst_R = _worst_site_error(arm, export, [_random_q(arm, rng) for _ in range(25)])
    assert "tool" in export.site_names
    assert worst_p < 1e-9
    assert worst_R < 1e-9


def test_joints_and_limits_follow_the_plant():
    plant = _scenario_plant("virtual_rcm")
    export = ExportMjcf(plant)
    model = mujoco.MjModel.from_xml_string(export.xml)
    assert model.nq == plant.num_positions() == len(export.joint_names)
    kinds = {"revolute": mujoco.mjtJoint.mjJNT_HINGE, "prismatic": mujoco.mjtJoint.mjJNT_SLIDE}
    for i, name in enumerate(export.joint_names):
        joint = plant.GetJointByName(name)
        assert export.position_indices[i] == joint.position_start()
        assert model.jnt_type[model.joint(name).id] == kinds[joint.type_name()]
        np.testing.assert_array_equal(
            model.jnt_range[model.joint(name).id],
            [joint.position_lower_limits()[0], joint.position_upper_limits()[0]],
        )
    q = np.arange(7.0)
    np.testing.assert_array_equal(export.to_drake(export.to_mujoco(q)), q)


def _two_chain_plant():
    """Two branches, joints added out of tree order, offsets and rotated joint frames."""
    plant = MultibodyPlant(0.0)
    M = SpatialInertia(1.0, [0.01, 0.0, 0.02], UnitInertia(0.1, 0.2, 0.15))
    bodies = {name: plant.AddRigidBody(name, M) for name in ("a1", "a2", "b1", "b2", "c")}
    X = RigidTransform(RollPitchYaw(0.3, -0.2, 0.7), [0.1, 0.0, 0.2])
    Y = RigidTransform(RollPitchYaw(-0.5, 0.4, 0.1), [0.0, -0.05, 0.12])
    world = plant.world_frame()

    def offset_frame(name, body, X_BF):
        from pydrake.multibody.tree import FixedOffsetFrame

        return plant.AddFrame(FixedOffsetFrame(name, body.body_frame(), X_BF))

    plant.AddJoint(
        RevoluteJoint(
            "jb2", offset_frame("b1_out", bodies["b1"], Y), bodies["b2"].body_frame(), [0, 1, 1]
        )
    )
    plant.AddJoint(PrismaticJoint("ja1", world, bodies["a1"].body_frame(), [1, 0, 0], -0.2, 0.2))
    plant.AddJoint(
        RevoluteJoint(
            "ja2",
            offset_frame("a1_out", bodies["a1"], X),
            offset_frame("a2_in", bodies["a2"], Y),
            [0, 0, 1],
        )
    )
    plant.AddJoint(
        RevoluteJoint(
            "jb1", offset_frame("w_b", plant.world_body(), X), bodies["b1"].body_frame(), [1, 0, 0]
        )
    )
    plant.AddJoint(WeldJoint("weld_c", bodies["a2"].body_frame(), bodies["c"].body_frame(), Y))
    offset_frame("tip", bodies["c"], X)
    offset_frame("other_tip", bodies["b2"], Y)
    plant.Finalize()
    return plant


def test_branches_out_of_order_map_positions():
    plant = _two_chain_plant()
    export = ExportMjcf(plant)
    assert sorted(export.joint_names) == ["ja1", "ja2", "jb1", "jb2"]
    assert {"tip", "other_tip"} <= set(export.site_names)
    rng = np.random.default_rng(3)
    worst_p, worst_R = _worst_site_error(plant, export, [rng.uniform(-2, 2, 4) for _ in range(25)])
    assert worst_p < 1e-9
    assert worst_R < 1e-9


def test_inertia_is_exported():
    plant = _two_chain_plant()
    model = mujoco.MjModel.from_xml_string(ExportMjcf(plant).xml)
    body = model.body("a1")
    assert body.mass[0] == pytest.approx(1.0)
    np.testing.assert_allclose(body.ipos, [0.01, 0.0, 0.02], atol=1e-12)


def test_refuses_floating_bodies_and_unfinalized_plants():
    plant = MultibodyPlant(0.0)
    plant.AddRigidBody("free", SpatialInertia(1.0, np.zeros(3), UnitInertia(0.1, 0.1, 0.1)))
    with pytest.raises(ModelError) as e:
        ExportMjcf(plant)
    assert str(e.value) == "ExportMjcf needs a finalized MultibodyPlant"
    plant.Finalize()
    assert plant.get_joint(JointIndex(0)).type_name() == "quaternion_floating"
    with pytest.raises(ModelError) as e:
        ExportMjcf(plant)
    assert str(e.value) == (
        "joint 'free' is a quaternion_floating joint; the MJCF export handles revolute, "
        "prismatic and weld joints"
    )
