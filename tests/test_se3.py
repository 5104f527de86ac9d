"""Properties of graspexp.se3: group axioms, round trips, sign invariance."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from graspexp import se3
from graspexp.se3 import Pose

finite = st.floats(-1.0, 1.0, allow_nan=False, allow_infinity=False)
quats = (
    arrays(float, 4, elements=finite)
    .filter(lambda q: np.linalg.norm(q) > 1e-3)
    .map(se3.quat_normalize)
)
vecs = arrays(float, 3, elements=st.floats(-2.0, 2.0, allow_nan=False))


def same_rotation(a, b, tol=1e-9):
    return abs(abs(np.dot(a, b)) - 1.0) < tol


@given(quats, quats, quats)
def test_multiplication_is_associative(a, b, c):
    left = se3.quat_mul(se3.quat_mul(a, b), c)
    right = se3.quat_mul(a, se3.quat_mul(b, c))
    np.testing.assert_allclose(left, right, atol=1e-12)


@given(quats)
def test_conjugate_is_inverse(q):
    np.testing.assert_allclose(se3.quat_mul(q, se3.quat_conj(q)), [1, 0, 0, 0], atol=1e-12)


@given(quats, vecs)
def test_rotate_matches_matrix(q, v):
    np.testing.assert_allclose(se3.quat_rotate(q, v), se3.quat_to_matrix(q) @ v, atol=1e-12)


@given(quats, quats, vecs)
def test_product_composes_rotations(a, b, v):
    np.testing.assert_allclose(
        se3.quat_rotate(se3.quat_mul(a, b), v),
        se3.quat_rotate(a, se3.quat_rotate(b, v)),
        atol=1e-12,
    )


@given(quats)
def test_matrix_round_trip_and_sign(q):
    m = se3.quat_to_matrix(q)
    np.testing.assert_allclose(m @ m.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(m) > 0
    back = se3.matrix_to_quat(m)
    assert back[0] >= 0
    assert same_rotation(back, q)
    np.testing.assert_allclose(se3.quat_to_matrix(-q), m, atol=1e-15)


def test_matrix_to_quat_near_half_turns():
    # Rotations by ~pi stress the branch choice: the trace is near -1.
    rng = np.random.default_rng(3)
    axes = rng.standard_normal((200, 3))
    angles = np.pi - rng.uniform(0, 1e-6, 200)
    q = se3.axis_angle_to_quat(axes, angles)
    back = se3.matrix_to_quat(se3.quat_to_matrix(q))
    assert np.all(np.abs(np.abs(np.sum(back * q, axis=1)) - 1) < 1e-12)


@given(quats, quats)
def test_angle_is_sign_invariant_and_symmetric(a, b):
    angle = se3.quat_angle(a, b)
    assert 0.0 <= angle <= np.pi + 1e-12
    for x, y in [(-a, b), (a, -b), (b, a), (-b, -a)]:
        np.testing.assert_allclose(se3.quat_angle(x, y), angle, atol=1e-9)


@given(vecs.filter(lambda v: np.linalg.norm(v) > 1e-3), st.floats(0.0, np.pi))
def test_axis_angle_round_trip(axis, angle):
    q = se3.axis_angle_to_quat(axis, angle)
    np.testing.assert_allclose(se3.quat_angle(q, [1, 0, 0, 0]), angle, atol=1e-9)
    ax, an = se3.quat_to_axis_angle(q)
    np.testing.assert_allclose(an, angle, atol=1e-9)
    if 1e-6 < angle < np.pi - 1e-6:
        np.testing.assert_allclose(ax, axis / np.linalg.norm(axis), atol=1e-7)


def test_random_quaternions_are_uniform():
    # Haar measure: the rotation angle has density (1 - cos t) / pi on [0, pi], mean pi/2 + 2/pi.
    rng = np.random.default_rng(0)
    q = se3.random_quaternions(200_000, rng)
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-12)
    angles = se3.quat_angle(q, [1.0, 0, 0, 0])
    assert abs(angles.mean() - (np.pi / 2 + 2 / np.pi)) < 0.01
    # Rotated z axes are uniform on the sphere: each coordinate has mean 0 and variance 1/3.
    z = se3.quat_rotate(q, np.array([0.0, 0.0, 1.0]))
    np.testing.assert_allclose(z.mean(axis=0), 0.0, atol=0.01)
    np.testing.assert_allclose(z.var(axis=0), 1 / 3, atol=0.01)


@settings(max_examples=50)
@given(quats, vecs, quats, vecs, vecs)
def test_pose_group_axioms(qa, pa, qb, pb, x):
    a = Pose(pa, qa)
    b = Pose(pb, qb)
    np.testing.assert_allclose((a @ b).apply(x), a.apply(b.apply(x)), atol=1e-9)
    ident = a @ a.inverse()
    np.testing.assert_allclose(ident.position, 0.0, atol=1e-9)
    assert same_rotation(ident.quaternion, np.array([1.0, 0, 0, 0]))
    np.testing.assert_allclose(a.inverse().apply(a.apply(x)), x, atol=1e-9)
    np.testing.assert_allclose(
        a.as_matrix() @ np.append(x, 1.0), np.append(a.apply(x), 1.0), atol=1e-9
    )
    back = Pose.from_matrix(a.as_matrix())
    np.testing.assert_allclose(back.position, pa, atol=1e-12)
    assert same_rotation(back.quaternion, qa)


def test_pose_dict_round_trip_is_json_ready():
    import json

    p = Pose(np.array([0.1, -0.2, 0.3]), se3.axis_angle_to_quat([0, 0, 1], 0.5))
    d = json.loads(json.dumps(p.to_dict()))
    q = Pose.from_dict(d)
    np.testing.assert_allclose(q.position, p.position)
    np.testing.assert_allclose(q.quaternion, p.quaternion)


def test_vectorized_over_leading_axes():
    rng = np.random.default_rng(1)
    q = se3.random_quaternions((5, 7), rng)
    v = rng.standard_normal((5, 7, 3))
    assert se3.quat_rotate(q, v).shape == (5, 7, 3)
    assert se3.quat_to_matrix(q).shape == (5, 7, 3, 3)
    assert se3.matrix_to_quat(se3.quat_to_matrix(q)).shape == (5, 7, 4)
    assert se3.quat_angle(q, q[:, :1]).shape == (5, 7)


@given(st.floats(-10.0, 10.0, allow_nan=False))
def test_rot_z_is_the_turn_about_z(angle):
    q = se3.axis_angle_to_quat(np.array([0.0, 0.0, 1.0]), angle)
    np.testing.assert_allclose(se3.rot_z(angle), se3.quat_to_matrix(q), atol=1e-12)


@given(vecs, vecs)
def test_skew_is_the_cross_product(v, u):
    np.testing.assert_allclose(se3.skew(v) @ u, np.cross(v, u), atol=1e-12)


@given(vecs.filter(lambda v: np.linalg.norm(v) > 1e-9))
def test_exp_so3_is_the_rotation_of_the_rotation_vector(w):
    angle = np.linalg.norm(w)
    q = se3.axis_angle_to_quat(w / angle, angle)
    np.testing.assert_allclose(se3.exp_so3(w), se3.quat_to_matrix(q), atol=1e-12)


def test_exp_so3_near_zero_and_over_leading_axes():
    rng = np.random.default_rng(2)
    w = rng.standard_normal((4, 6, 3))
    w[0, 0] = 0.0
    w[1, 2] = 1e-13
    r = se3.exp_so3(w)
    assert r.shape == (4, 6, 3, 3)
    np.testing.assert_array_equal(r[0, 0], np.eye(3))
    np.testing.assert_allclose(r[1, 2], np.eye(3) + se3.skew(w[1, 2]), atol=1e-15)
    for i, j in [(2, 3), (3, 5)]:
        np.testing.assert_allclose(r[i, j], se3.exp_so3(w[i, j][None])[0], atol=1e-15)
    np.testing.assert_allclose(np.swapaxes(r, -1, -2) @ r, np.broadcast_to(np.eye(3), r.shape),
                               atol=1e-12)  # fmt: skip


def test_rotate_each_turns_each_set_by_its_rotation():
    rng = np.random.default_rng(4)
    rot = se3.quat_to_matrix(se3.random_quaternions(5, rng))
    v = rng.standard_normal((5, 7, 3))
    np.testing.assert_allclose(
        se3.rotate_each(rot, v), np.einsum("hij,hnj->hni", rot, v), atol=1e-12
    )
