use super::*;

fn close(a: &[f64], b: &[f64]) -> bool {
    a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-12)
}

fn bits(a: &[f64]) -> Vec<u64> {
    a.iter().map(|x| x.to_bits()).collect()
}

/// A small deterministic generator of numbers in [-1, 1).
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
        (self.0 >> 11) as f64 / (1u64 << 52) as f64 - 1.0
    }
    fn quat(&mut self) -> Quat {
        quat_normalize([self.next(), self.next(), self.next(), self.next()])
    }
    fn vec(&mut self) -> Vec3 {
        [self.next(), self.next(), self.next()]
    }
}

#[test]
fn quaternion_matrix_round_trip() {
    let q = quat_normalize([0.3, -0.5, 0.7, 0.1]);
    let back = mat_to_quat(quat_to_mat(q));
    assert!(close(&q, &back) || close(&q, &back.map(|x| -x)));
}

#[test]
fn z_to_vec_maps_z_onto_the_vector() {
    for v in [[1.0, 0.0, 0.0], [0.0, 0.0, -2.0], [0.3, -0.4, 0.5], [0.0, 0.0, 1.0]] {
        let q = quat_z_to_vec(v);
        assert!(close(&quat_rotate(q, [0.0, 0.0, 1.0]), &normalize_or_keep(v)), "{v:?}");
    }
    assert_eq!(quat_z_to_vec([0.0; 3]), QUAT_IDENTITY);
}

#[test]
fn axis_angle_rotates_x_to_y_about_z() {
    let q = axis_angle([0.0, 0.0, 1.0], std::f64::consts::FRAC_PI_2);
    assert!(close(&quat_rotate(q, [1.0, 0.0, 0.0]), &[0.0, 1.0, 0.0]));
}

#[test]
fn rot_vec_quat_matches_the_matrix() {
    let mut q = [0.3, -0.5, 0.7, 0.1];
    normalize4(&mut q);
    let v = [0.2, -1.3, 0.7];
    assert!(close(&rot_vec_quat(v, q), &mat_vec(quat2mat(q), v)));
    assert!(close(&rot_vec_quat(v, q), &quat_rotate(q, v)));
}

#[test]
fn quat_integrate_then_sub_quat_recovers_the_velocity() {
    let mut q = [0.9, 0.1, -0.2, 0.3];
    normalize4(&mut q);
    let q0 = q;
    let w = [0.4, -0.8, 1.1];
    quat_integrate(&mut q, w, 0.5);
    let back = sub_quat(q, q0);
    assert!(close(&back, &scale(w, 0.5)), "{back:?}");
}

/// The engine twins differ from the plain formulas only by their shortcuts:
/// away from them the bits agree.
#[test]
fn engine_twins_agree_bit_for_bit_away_from_their_shortcuts() {
    let mut r = Lcg(3);
    for _ in 0..1000 {
        let q = r.quat();
        assert_eq!(bits(&quat2mat(q)), bits(&quat_to_mat(q)));
        let axis = normalize(r.vec());
        let angle = 3.0 * r.next();
        assert_eq!(bits(&axis_angle2quat(axis, angle)), bits(&axis_angle(axis, angle)));
        let v = r.vec();
        let mut w = v;
        let n = normalize3(&mut w);
        assert_eq!(n.to_bits(), norm(v).to_bits());
        assert_eq!(bits(&w), bits(&normalize(v)));
        assert_eq!(bits(&w), bits(&normalize_or_keep(v)));
    }
}

/// Where the shortcuts apply they give `+0.0`, the formulas keep signed zeros.
#[test]
fn shortcuts_are_where_the_twins_differ() {
    let q = [1.0, -0.0, 0.0, 0.0];
    assert_eq!(bits(&quat2mat(q)), bits(&MAT3_IDENTITY));
    assert_eq!(quat_to_mat(q)[1].to_bits(), (-0.0f64).to_bits());
    assert_eq!(bits(&axis_angle2quat([-1.0, 0.0, 0.0], 0.0)), bits(&QUAT_IDENTITY));
    assert_eq!(axis_angle([-1.0, 0.0, 0.0], 0.0)[1].to_bits(), (-0.0f64).to_bits());
    assert_eq!(rot_vec_quat([-0.0, 1.0, 2.0], QUAT_IDENTITY)[0].to_bits(), (-0.0f64).to_bits());
    assert_eq!(normalize([0.0; 3]), [1.0, 0.0, 0.0]);
    assert_eq!(normalize_or_keep([0.0; 3]), [0.0; 3]);
    let mut u = [0.6, 0.0, 0.8, 0.0];
    let before = u;
    normalize4(&mut u);
    assert_eq!(bits(&u), bits(&before), "within MINVAL of unit length: unchanged");
}

#[test]
fn matrix_helpers() {
    let mut r = Lcg(5);
    let (a, b, v) = (quat2mat(r.quat()), quat2mat(r.quat()), r.vec());
    assert!(close(&mat_t_vec(a, v), &mat_vec(transpose(a), v)));
    let ab = mat_t_mat(a, b);
    for k in 0..3 {
        assert!(close(&col(ab, k), &mat_t_vec(a, col(b, k))));
    }
    assert!(abs_mat(a).iter().all(|x| *x >= 0.0));
    assert_eq!(v3(&[1.0, 2.0, 3.0, 4.0]), [1.0, 2.0, 3.0]);
    assert_eq!(q4(&[1.0, 2.0, 3.0, 4.0, 5.0]), [1.0, 2.0, 3.0, 4.0]);
    assert_eq!(m9(&MAT3_IDENTITY), MAT3_IDENTITY);
    assert_eq!(add_scaled([1.0, 2.0, 3.0], [1.0, 1.0, 1.0], 2.0), add([1.0, 2.0, 3.0], scale([1.0; 3], 2.0)));
    assert_eq!(sub(cross([1.0, 0.0, 0.0], [0.0, 1.0, 0.0]), [0.0, 0.0, 1.0]), [0.0; 3]);
}

#[test]
fn frame_mul_composes_poses() {
    let q = axis_angle([0.0, 0.0, 1.0], std::f64::consts::FRAC_PI_2);
    let (p, r) = frame_mul([1.0, 0.0, 0.0], q, [1.0, 0.0, 0.0], q);
    assert!(close(&p, &[1.0, 1.0, 0.0]));
    assert!(close(&quat_rotate(r, [1.0, 0.0, 0.0]), &[-1.0, 0.0, 0.0]));
    assert!(close(&mul_quat(q, quat_conj(q)), &QUAT_IDENTITY));
}
