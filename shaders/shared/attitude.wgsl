// Quaternion helpers, scalar first [qw, qx, qy, qz], body -> NED.
// Twin: src/attitude.rs (kept in sync with that file; same formulas, f32).
// The exponential map of a rotation vector is quat_from_rotvec_f32 in
// moves.wgsl (straight-line, twin backend::cpu::inject): no WGSL sin/cos.

// Hamilton product a * b (attitude::quat_mul).
fn quat_mul(a: vec4<f32>, b: vec4<f32>) -> vec4<f32> {
    return vec4<f32>(
        a.x * b.x - a.y * b.y - a.z * b.z - a.w * b.w,
        a.x * b.y + a.y * b.x + a.z * b.w - a.w * b.z,
        a.x * b.z - a.y * b.w + a.z * b.x + a.w * b.y,
        a.x * b.w + a.y * b.z - a.z * b.y + a.w * b.x,
    );
}

// Conjugate (attitude::quat_conj).
fn quat_conj(q: vec4<f32>) -> vec4<f32> {
    return vec4<f32>(q.x, -q.y, -q.z, -q.w);
}

// Rotation matrix body -> NED, eq. (15) (attitude::rot_quat). WGSL matrices
// are built from columns: column j holds R[0][j], R[1][j], R[2][j].
fn rot_quat(q: vec4<f32>) -> mat3x3<f32> {
    let n = q.x;
    let e1 = q.y;
    let e2 = q.z;
    let e3 = q.w;
    return mat3x3<f32>(
        vec3<f32>(1.0 - 2.0 * (e2 * e2 + e3 * e3), 2.0 * (e1 * e2 + e3 * n), 2.0 * (e1 * e3 - e2 * n)),
        vec3<f32>(2.0 * (e1 * e2 - e3 * n), 1.0 - 2.0 * (e1 * e1 + e3 * e3), 2.0 * (e2 * e3 + e1 * n)),
        vec3<f32>(2.0 * (e1 * e3 + e2 * n), 2.0 * (e2 * e3 - e1 * n), 1.0 - 2.0 * (e1 * e1 + e2 * e2)),
    );
}

// Quaternion rate T_q(q) w, eq. (16), with the 1/2 (attitude::t_quat times w).
fn t_quat_mul(q: vec4<f32>, w: vec3<f32>) -> vec4<f32> {
    return 0.5 * vec4<f32>(
        -q.y * w.x - q.z * w.y - q.w * w.z,
        q.x * w.x - q.w * w.y + q.z * w.z,
        q.w * w.x + q.x * w.y - q.y * w.z,
        -q.z * w.x + q.y * w.y + q.x * w.z,
    );
}

// Angle wrapped into (-pi, pi] (attitude::wrap_angle; WGSL's float % is
// x - y trunc(x / y), Rust's fmod, the same for the |x| < 2 pi it meets).
fn wrap_angle(a: f32) -> f32 {
    let two_pi = 6.28318530717958647692;
    let pi = 3.14159265358979323846;
    var x = a % two_pi;
    if x > pi {
        x -= two_pi;
    } else if x <= -pi {
        x += two_pi;
    }
    return x;
}

// q / |q| (14), identity for a zero or non-finite norm (backend::cpu::propagate::quat_unit; used by
// propagate, jitter and mapr).
fn quat_unit(q: vec4<f32>) -> vec4<f32> {
    let n2 = q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w;
    if n2 > 0.0 && n2 < 3.4e38 {
        let inv = 1.0 / sqrt(n2);
        return vec4<f32>(q.x * inv, q.y * inv, q.z * inv, q.w * inv);
    }
    return vec4<f32>(1.0, 0.0, 0.0, 0.0);
}
