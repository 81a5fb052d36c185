// Prepended to every kernel of the GPU (the step's, after it common.wgsl, and the list
// builder's). The scalar type is chosen here and only here (icetank_core::math::Real on the
// host).
alias Real = f64;
alias Vec3 = vec3<f64>;

const PI: Real = 3.141592653589793lf;
const ZERO3: Vec3 = vec3<f64>(0.0lf, 0.0lf, 0.0lf);

// The products in the order glam evaluates them on the host, so that both backends round the
// same way (only a fused multiply–add the driver may form differs).
fn dot3(a: Vec3, b: Vec3) -> Real {
    return a.x * b.x + a.y * b.y + a.z * b.z;
}

fn cross3(a: Vec3, b: Vec3) -> Vec3 {
    return Vec3(a.y * b.z - b.y * a.z, a.z * b.x - b.z * a.x, a.x * b.y - b.x * a.y);
}

fn length3(a: Vec3) -> Real {
    return sqrt(dot3(a, a));
}

// Workgroups are laid out in two dimensions when one would pass the device's limit.
const WORKGROUP: u32 = 64u;

fn item(gid: vec3<u32>, groups: vec3<u32>) -> u32 {
    return gid.x + gid.y * groups.x * WORKGROUP;
}
