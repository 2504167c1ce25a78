"""Task-space helpers: correction tasks, box/pose sampling, densify-and-verify of leg extremes."""
import numpy as np

from brace_design.kinematics import leg_lengths
from brace_design.kinematics.taskspace import (correction_task, displaced_pose, leg_length_extremes,
                                               sample_task_space)
from brace_design.model import TaskSpace


def test_correction_task_centres_the_region():
    t = correction_task(shift_x=0.01, derotation=np.deg2rad(5))
    q = sample_task_space(t, n_boundary=32, n_interior=32)
    r = np.sqrt(np.sum(((q - t.centre) / t.semi_axes) ** 2, axis=1))
    assert r.max() <= 1 + 1e-12 and np.allclose(q[0], t.centre)


def test_box_and_pose_lists():
    box = TaskSpace(kind="box", semi_axes=[0.01, 0.01, 0.005, 0.05, 0.05, 0.1])
    q = sample_task_space(box, n_boundary=32, n_interior=32)
    assert np.all(np.abs(q) <= box.semi_axes + 1e-15)
    assert np.sum(np.all(np.isclose(np.abs(q), box.semi_axes), axis=1)) == 64   # all 2^6 corners
    poses = TaskSpace(kind="poses", poses=np.ones((5, 6)) * 0.01, scale=2.0)
    assert np.allclose(sample_task_space(poses), 0.02)


def test_leg_extremes_beat_samples_and_bound_dense_sampling(design):
    g = design.lower
    t = TaskSpace()
    q = sample_task_space(t, n_boundary=24, n_interior=8)
    ext = leg_length_extremes(g, t, q)
    assert np.all(ext["L_max"] >= ext["sampled_L_max"]) and np.all(ext["L_min"] <= ext["sampled_L_min"])
    # the verified extremes lie in the region and reproduce their lengths
    for key_q, key_L in (("q_max", "L_max"), ("q_min", "L_min")):
        r = np.sqrt(np.sum((ext[key_q] / t.semi_axes) ** 2, axis=1))
        assert r.max() <= 1 + 1e-9
        L = leg_lengths(g.p_base, g.p_platform, displaced_pose(g.T_home, ext[key_q]))
        assert np.allclose(np.diag(L), ext[key_L], atol=1e-15)
    # a dense independent sample of the boundary never exceeds them (and gets close)
    rng = np.random.default_rng(5)
    z = rng.normal(size=(200_000, 6))
    z /= np.linalg.norm(z, axis=1, keepdims=True)
    Ld = leg_lengths(g.p_base, g.p_platform, displaced_pose(g.T_home, z * t.semi_axes))
    assert np.all(Ld.max(0) <= ext["L_max"] + 1e-12) and np.all(Ld.min(0) >= ext["L_min"] - 1e-12)
    # (200k random boundary points still miss the optimum by up to ~0.3 mm; the 56 samples by ~5 mm)
    assert np.all(ext["L_max"] - Ld.max(0) < 5e-4) and np.all(Ld.min(0) - ext["L_min"] < 5e-4)
    assert ext["stroke_margin"] <= min(np.min(ext["sampled_L_min"] - g.actuator.L_min),
                                       np.min(g.actuator.L_max - ext["sampled_L_max"]))


def test_hull_leg_extremes_bound_a_dense_sample_of_the_hull(design):
    # the modes' hull (default prescription): SLSQP over the blend weights must bound a dense,
    # independent sample of the hull's facets and stay inside the hull (L1 norm <= 1)
    from brace_design.prescription import default_prescription
    g = design.lower
    t = default_prescription().task("lower")
    s = np.asarray(t.semi_axes)
    q = sample_task_space(t, n_boundary=24, n_interior=8)
    ext = leg_length_extremes(g, t, q)
    for key_q in ("q_max", "q_min"):
        assert np.abs(ext[key_q] / s).sum(1).max() <= 1 + 1e-9
    # the extremes of a near-linear function lie at or near the vertices: sample every edge
    # finely (the 12 vertices +-s_i e_i, 60 edges x 201 points) and the facets at random
    V = np.concatenate([np.diag(s), -np.diag(s)])
    tt = np.linspace(0, 1, 201)[:, None]
    edges = [V[i] * (1 - tt) + V[j] * tt for i in range(12) for j in range(i + 1, 12) if j - i != 6]
    rng = np.random.default_rng(7)
    w = rng.dirichlet(np.ones(6), 50_000) * rng.choice([-1.0, 1.0], (50_000, 6))
    Ld = leg_lengths(g.p_base, g.p_platform, displaced_pose(g.T_home, np.concatenate(edges + [w * s])))
    assert np.all(Ld.max(0) <= ext["L_max"] + 1e-12) and np.all(Ld.min(0) >= ext["L_min"] - 1e-12)
    assert np.all(ext["L_max"] - Ld.max(0) < 5e-4) and np.all(Ld.min(0) - ext["L_min"] < 5e-4)
