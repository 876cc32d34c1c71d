"""The MJCF model against the paper's corrected Eqs. 2-4, and the loop's model terms (mjexo.terms) too."""

import mujoco
import numpy as np

from mjexo import analytic

TOL = 1e-10  # analytic and MuJoCo evaluate the same closed forms; differences are rounding only


def _random_states(rng, n=200):
    return rng.uniform(-np.pi, np.pi, (n, 2)), rng.uniform(-5, 5, (n, 2))


def test_table2_masses_and_timestep(arm):
    m = arm.model
    p = analytic.TwoLinkParams()
    assert m.opt.timestep == 0.001
    np.testing.assert_array_equal(m.body_mass[1:], [p.m1, p.m2])
    np.testing.assert_array_equal(m.body_inertia[1:, 1], [p.i1, p.i2])
    np.testing.assert_array_equal(m.body_ipos[1:, 0], [p.lc1, p.lc2])
    assert m.body_pos[2, 0] == p.l1
    assert arm.joint_names == ("shoulder", "elbow")
    assert m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_AUTORESET


def test_mass_matrix_equals_corrected_eq2(arm, rng):
    m, d = arm.model, mujoco.MjData(arm.model)
    q, _ = _random_states(rng)
    expected = analytic.mass_matrix(analytic.TwoLinkParams(), q)
    for i in range(len(q)):
        d.qpos[:] = q[i]
        mujoco.mj_forward(m, d)
        full = np.zeros((2, 2))
        mujoco.mj_fullM(m, d, full)
        np.testing.assert_allclose(full, expected[i], atol=TOL, rtol=0)


def test_gravity_and_coriolis_equal_corrected_eqs3_4(arm, rng):
    m, d = arm.model, mujoco.MjData(arm.model)
    p = analytic.TwoLinkParams()
    q, qd = _random_states(rng)
    g = analytic.gravity(p, q)
    c = analytic.coriolis_matrix(p, q, qd)
    for i in range(len(q)):
        d.qpos[:], d.qvel[:] = q[i], 0.0
        mujoco.mj_forward(m, d)
        np.testing.assert_allclose(d.qfrc_bias, g[i], atol=TOL, rtol=0)
        d.qvel[:] = qd[i]
        mujoco.mj_forward(m, d)
        np.testing.assert_allclose(d.qfrc_bias - g[i], c[i] @ qd[i], atol=TOL, rtol=0)


def test_paper_eq2_as_printed_is_not_mujocos(arm):
    """The typo is real: Eq. 2's off-diagonal with the factor 2 differs from the physics."""
    p = analytic.TwoLinkParams()
    q = np.array([[0.0, 0.3]])
    printed_m12 = p.i2 + p.m2 * (p.lc2**2 + 2 * p.l1 * p.lc2 * np.cos(0.3))
    assert abs(printed_m12 - analytic.mass_matrix(p, q)[0, 0, 1]) > 1e-2


def test_loop_terms_equal_corrected_eqs_and_mujoco(arm, rng):
    """mjexo.terms (the compiled code the loop runs, posing a scratch mjData) against the corrected
    Eqs. 2 and 4, and against MuJoCo's own qfrc_bias at zero velocity; M^-1 is M's inverse."""
    q, _ = _random_states(rng)
    p = analytic.TwoLinkParams()
    gravity, mass, mass_inv = arm.terms(q)
    np.testing.assert_allclose(gravity, analytic.gravity(p, q), atol=TOL, rtol=0)
    np.testing.assert_allclose(mass, analytic.mass_matrix(p, q), atol=TOL, rtol=0)
    np.testing.assert_allclose(mass_inv @ mass, np.broadcast_to(np.eye(2), mass.shape), atol=TOL, rtol=0)
    m, d = arm.model, mujoco.MjData(arm.model)
    for i in range(0, len(q), 20):
        d.qpos[:], d.qvel[:] = q[i], 0.0
        mujoco.mj_forward(m, d)
        np.testing.assert_allclose(gravity[i], d.qfrc_bias, atol=TOL, rtol=0)


def test_terms_on_the_plants_data_equal_a_posed_second_data(arm, rng):
    """After mj_step1 the plant's own data gives the terms a second mjData posed at the same angles
    gives (the loop's two paths), bit for bit."""
    from mjexo import terms
    m = arm.model
    plant, posed = mujoco.MjData(m), mujoco.MjData(m)
    mujoco.mj_forward(m, posed)
    j = arm.joints
    work = lambda: (np.empty(2 * m.nv), np.empty(2 * m.nv))  # noqa: E731
    for q in rng.uniform(-2, 2, (20, 2)):
        plant.qpos[:], plant.qvel[:] = q, rng.normal(size=2)
        mujoco.mj_step1(m, plant)
        out_a = (np.empty(2), np.empty((2, 2)), np.empty((2, 2)))
        out_b = (np.empty(2), np.empty((2, 2)), np.empty((2, 2)))
        terms.terms_at(m._address, plant._address, m.nv, terms.addresses(m, plant), j.joint, j.body, j.qpos, j.dof,
                       m.opt.gravity.copy(), q.copy(), False, terms.ALL_TERMS,
                       terms.positions(terms.addresses(m, plant), j.dof), *work(), *out_a)
        terms.terms_at(m._address, posed._address, m.nv, terms.addresses(m, posed), j.joint, j.body, j.qpos, j.dof,
                       m.opt.gravity.copy(), q.copy(), True, terms.ALL_TERMS,
                       terms.positions(terms.addresses(m, posed), j.dof), *work(), *out_b)
        for a, b in zip(out_a, out_b):
            np.testing.assert_array_equal(a, b)


def test_mass_read_from_mujocos_sparse_rows_equals_mj_fullM(arm, rng, tmp_path):
    """mjexo.terms reads M out of MuJoCo's compressed lower triangle (d.M): the entries mj_fullM
    copies, bit for bit, on the paper's arm and on a coupled model (exoskeleton and human arm on
    separate branches: entries off the sparsity pattern are 0)."""
    from mjexo import terms
    from mjexo.anthropometry import write_coupled_model
    from mjexo.arm import load_arm
    write_coupled_model(tmp_path / "coupled.xml", 1.741, 73.0)
    for model_arm in (arm, load_arm(tmp_path / "coupled.xml")):
        m, d = model_arm.model, mujoco.MjData(model_arm.model)
        j, ndof = model_arm.joints, model_arm.ndof
        for _ in range(5):
            d.qpos[:] = rng.uniform(-1, 1, m.nq)
            mujoco.mj_step1(m, d)
            full = np.zeros((m.nv, m.nv))
            mujoco.mj_fullM(m, d, full)
            out = (np.empty(ndof), np.empty((ndof, ndof)), np.empty((ndof, ndof)))
            addr = terms.addresses(m, d)
            terms.terms_at(m._address, d._address, m.nv, addr, j.joint, j.body, j.qpos, j.dof,
                           m.opt.gravity.copy(), d.qpos[j.qpos].copy(), False, terms.ALL_TERMS,
                           terms.positions(addr, j.dof), np.empty(ndof * m.nv), np.empty(ndof * m.nv), *out)
            np.testing.assert_array_equal(out[1], full[np.ix_(j.dof, j.dof)])
        if model_arm is not arm:  # the human's dofs are on their own branch
            human = [dof for dof in range(m.nv) if dof not in set(j.dof)]
            assert human and np.all(full[np.ix_(j.dof, human)] == 0.0)


def test_torque_limits_and_ranges_from_model(arm):
    np.testing.assert_array_equal(arm.torque_limits, [[-60, 60], [-40, 40]])
    np.testing.assert_allclose(np.degrees(arm.joint_ranges), [[-90, 150], [-20, 145]])


def test_collision_stage_off_only_where_nothing_can_collide(arm, tmp_path):
    """The paper's geoms are visual: the contact stage is disabled at load, and the motion is the
    same bit for bit as with it (it could find nothing); a model whose geoms can collide keeps it."""
    from mjexo.arm import can_collide, load_arm
    contact = int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    assert not can_collide(arm.model) and arm.model.opt.disableflags & contact
    with_stage = mujoco.MjModel.from_xml_path(str(arm.path))
    assert not with_stage.opt.disableflags & contact
    runs = []
    for m in (arm.model, with_stage):
        d = mujoco.MjData(m)
        qpos = []
        for k in range(500):
            d.ctrl[:] = (8.0 * np.sin(0.01 * k), -3.0)
            mujoco.mj_step(m, d)
            qpos.append(d.qpos.copy())
        runs.append(np.array(qpos))
    assert np.abs(runs[0][-1] - runs[0][0]).max() > 0.1  # it moved
    assert np.array_equal(runs[0], runs[1])
    text = arm.path.read_text().replace('<geom contype="0" conaffinity="0"', '<geom contype="1" conaffinity="1"')
    (tmp_path / "colliding.xml").write_text(text.replace('file="common/', f'file="{arm.path.parent}/common/'))
    colliding = load_arm(tmp_path / "colliding.xml")
    assert can_collide(colliding.model) and not colliding.model.opt.disableflags & contact
