"""Regressions of the human-belief inference built from failing simulated situations."""

from __future__ import annotations

from dataclasses import replace

import pytest

pytest.importorskip("gtsam")
pytest.importorskip("open3d")

from tmm_prob.belief import BeliefState  # noqa: E402
from tmm_prob.estimators.factor_graph import FactorGraphEstimator  # noqa: E402
from tmm_prob.experiments import class_sizes_m, person_model  # noqa: E402
from tmm_prob.human.inference import HumanBeliefInference  # noqa: E402
from tmm_prob.human.rendered import RenderedView, RenderedViewParams  # noqa: E402
from tmm_prob.metrics import smcc  # noqa: E402
from tmm_prob.perception import GroundTruthPerception  # noqa: E402
from tmm_prob.sim.simulator import SimParams, simulate  # noqa: E402


@pytest.mark.slow
def test_two_knives_seen_side_by_side_both_take_the_new_place():
    """loft, seed 0, the first 6 s: two knives moved side by side (0.17 m apart) and the person glimpses both
    in one frame; the third, unmoved, knife was seen at its place.  The rendered view under the gaze
    hypotheses took in one of the two at the edge of its pixel threshold and missed the other, so the one
    seen took its neighbour's believed place and the person's belief of the class kept two knives at the old
    place (the unmoved knife's slot scored 7 m off).  Seen together, the class is right."""
    sim = SimParams()
    ep = simulate("ParentsAreOut", seed=0, household="loft", duration_s=6.0, rate_hz=10.0, params=sim)
    camera = ep.steps[0].person_frame.camera
    params, ranges = person_model(camera, sim.min_object_pixels)
    sight = ep.household.occupancy_grid(ep.grid.resolution, min_height_m=1.5)
    view = RenderedView(ep.household.static_mesh(), camera, class_sizes_m(),
                        RenderedViewParams(min_pixels=sim.min_object_pixels))
    knives = [i for i in ep.object_ids if ep.initial_person_belief[i].cls == "cutleryknife"]
    errors = {}
    for r in (0.0, params.covisible_m):
        robot = FactorGraphEstimator()
        robot.initialize(ep.initial_robot_belief)
        inf = HumanBeliefInference(robot, ep.grid, replace(params, covisible_m=r, prism=None), sight_grid=sight,
                                   class_range_m=ranges, class_size_m=class_sizes_m(), rendered_view=view)
        inf.initialize(ep.initial_person_belief)
        perception = GroundTruthPerception()
        for st in ep.steps:
            obs, sightings = perception.perceive(st.robot_frame)
            inf.observe_robot(robot.update(obs, st.t, st.robot_frame.sensor_view()))
            for s in sightings:
                inf.on_sighting(s)
        truth = ep.steps[-1].person_belief
        b = inf.point_belief()
        errors[r] = smcc(BeliefState([b[i] for i in knives]), BeliefState([truth[i] for i in knives])) / len(knives)
    assert errors[0.0] > 1.0  # the failing situation: a knife of the person's belief metres off
    assert errors[params.covisible_m] < 0.1
