"""Ground truth of the tool's contact, from the plant's contact results (for metrics only).

The controllers never see this: it is what ``metrics.json`` measures the force
loop and the force estimate against.
"""

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.plant import ContactResults
from pydrake.systems.framework import BasicVector, LeafSystem


class ToolContactTruth(LeafSystem):
    """Total contact force of the tool on everything else, where it acts, and the normal.

    Input ports:
      contact_results    the plant's ContactResults
    Output ports:
      tool_contact_W (10,)  [f (3) force of the tool ON the object, W [N];
                             p (3) contact point (area-weighted centroid) in W [m];
                             in_contact (1) 1 if any contact, else 0;
                             n (3) the object's outward unit normal over the contact
                             patch, W: the faces' normals weighted by the force each
                             carries (pressure x area); zeros without contact]

    The patch normal is the surface's own, as the contact model sees it: the real
    object is a triangle mesh, and the normal of the one triangle nearest the contact
    point jumps by the facet angle (3.75 deg on the barrel) as the tip crosses a facet
    edge, while a 90 N patch (radius ~7 mm) rests on two or three facets at once and the
    pressure pushes along their weighted mean.
    """

    def __init__(self, plant, tool_instance):
        super().__init__()
        inspector_ids = set()
        for index in plant.GetBodyIndices(tool_instance):
            inspector_ids.update(plant.GetCollisionGeometriesForBody(plant.get_body(index)))
        self._tool_geometries = inspector_ids
        self._tool_bodies = {int(i) for i in plant.GetBodyIndices(tool_instance)}
        self._results = self.DeclareAbstractInputPort("contact_results",
                                                      AbstractValue.Make(ContactResults()))
        self.DeclareVectorOutputPort("tool_contact_W", BasicVector(10), self._calc)

    def _calc(self, context, output) -> None:
        results = self._results.Eval(context)
        force = np.zeros(3)
        normal = np.zeros(3)
        weighted_point = np.zeros(3)
        weight = 0.0
        for i in range(results.num_hydroelastic_contacts()):
            info = results.hydroelastic_contact_info(i)
            surface = info.contact_surface()
            if surface.id_M() in self._tool_geometries:
                sign = -1.0  # F_Ac_W acts on M's body (the tool); the object gets −F
            elif surface.id_N() in self._tool_geometries:
                sign = 1.0
            else:
                continue
            f = sign * info.F_Ac_W().translational()
            force += f
            area = surface.total_area()
            weighted_point += area * surface.centroid()
            weight += area
            # Face normals point out of N into M; the object's outward normal is
            # +n when the tool is M, -n when it is N.
            normal += sign * -_pressure_weighted_normal(surface)
        for i in range(results.num_point_pair_contacts()):
            info = results.point_pair_contact_info(i)
            # contact_force() is the force on body B, in W.
            if int(info.bodyA_index()) in self._tool_bodies:
                f = info.contact_force()
            elif int(info.bodyB_index()) in self._tool_bodies:
                f = -info.contact_force()
            else:
                continue
            force += f
            weighted_point += info.contact_point()
            weight += 1.0
            # nhat_BA_W points from B into A, i.e. out of B.
            nhat = info.point_pair().nhat_BA_W
            normal += np.linalg.norm(f) * (nhat if int(info.bodyA_index()) in self._tool_bodies
                                           else -nhat)
        point = weighted_point / weight if weight > 0 else np.full(3, np.nan)
        norm = np.linalg.norm(normal)
        normal = normal / norm if norm > 0 else np.zeros(3)
        output.SetFromVector(np.concatenate([force, point, [1.0 if weight > 0 else 0.0],
                                             normal]))


def _pressure_weighted_normal(surface) -> np.ndarray:
    """Σ p_f A_f n_f over a hydroelastic contact surface's faces (p at each face's
    centroid, n out of N into M) [N], in W."""
    total = np.zeros(3)
    if surface.is_triangle():
        mesh, field = surface.tri_mesh_W(), surface.tri_e_MN()
    else:
        mesh, field = surface.poly_mesh_W(), surface.poly_e_MN()
    for face in range(surface.num_faces()):
        pressure = field.EvaluateCartesian(face, mesh.element_centroid(face))
        total += pressure * surface.area(face) * surface.face_normal(face)
    return total


class ArmBaseWrenchTruth(LeafSystem):
    """The true wrench the arm exerts on the vehicle at its mount, from the plant's joint
    reaction forces (for checking the force estimator's feed-forward; metrics only).

    Input ports:
      reaction_forces              the plant's reaction_forces output
    Output ports:
      wrench_arm_on_vehicle_C (6,) [m; f] about the vehicle's CB, in V [N·m, N]
    """

    def __init__(self, plant, vehicle, arm):
        super().__init__()
        from pydrake.multibody.tree import JointIndex

        hull = plant.GetBodyByName("hull", vehicle)
        base = plant.GetBodyByName("puma_link_0", arm)
        self._joint = None
        for i in range(plant.num_joints()):
            joint = plant.get_joint(JointIndex(i))
            if joint.parent_body().index() == hull.index() and (
                    joint.child_body().index() == base.index()):
                # The reaction port is indexed by joint ordinal (JointIndex in old Drake).
                self._joint = int(joint.ordinal()) if hasattr(joint, "ordinal") else i
                # A weld: Jc coincides with Jp, whose pose in the hull frame is fixed.
                self._X_VJc = joint.frame_on_parent().GetFixedPoseInBodyFrame()
        if self._joint is None:
            raise RuntimeError("no joint between the hull and the arm base")
        self._reactions = self.DeclareAbstractInputPort(
            "reaction_forces", plant.get_reaction_forces_output_port().Allocate())
        self.DeclareVectorOutputPort("wrench_arm_on_vehicle_C", BasicVector(6), self._calc)

    def _calc(self, context, output) -> None:
        F_CJc_Jc = self._reactions.Eval(context)[self._joint]
        R_VJc = self._X_VJc.rotation().matrix()
        f_V = -(R_VJc @ F_CJc_Jc.translational())
        m_V = -(R_VJc @ F_CJc_Jc.rotational())
        p_VJc = self._X_VJc.translation()
        output.SetFromVector(np.concatenate([m_V + np.cross(p_VJc, f_V), f_V]))
