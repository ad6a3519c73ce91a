//! The renderer's small vector helpers on `[T; 3]` for any [`Real`] (the scalar trait
//! itself is `hifihead_core::Real`, shared with the face networks and the SH basis).

pub(crate) use hifihead_core::Real;

pub(crate) type V3<T> = [T; 3];

#[inline(always)]
pub(crate) fn add<T: Real>(a: V3<T>, b: V3<T>) -> V3<T> {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

#[inline(always)]
pub(crate) fn sub<T: Real>(a: V3<T>, b: V3<T>) -> V3<T> {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

#[inline(always)]
pub(crate) fn scale<T: Real>(a: V3<T>, s: T) -> V3<T> {
    [a[0] * s, a[1] * s, a[2] * s]
}

#[inline(always)]
pub(crate) fn dot<T: Real>(a: V3<T>, b: V3<T>) -> T {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

#[inline(always)]
pub(crate) fn cross<T: Real>(a: V3<T>, b: V3<T>) -> V3<T> {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

#[inline(always)]
pub(crate) fn add_to<T: Real>(acc: &mut V3<T>, v: V3<T>) {
    acc[0] += v[0];
    acc[1] += v[1];
    acc[2] += v[2];
}

/// `acc += s · v`.
#[inline(always)]
pub(crate) fn axpy<T: Real>(acc: &mut V3<T>, s: T, v: V3<T>) {
    acc[0] += s * v[0];
    acc[1] += s * v[1];
    acc[2] += s * v[2];
}

#[inline(always)]
pub(crate) fn cast3<T: Real>(v: [f64; 3]) -> V3<T> {
    [T::c(v[0]), T::c(v[1]), T::c(v[2])]
}

/// The rotation matrix of a pose in `T` (row-major).
pub(crate) fn rotation<T: Real>(pose: &hifihead_core::Pose) -> [[T; 3]; 3] {
    let r = pose.rotation_matrix();
    let mut m = [[T::zero(); 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            m[i][j] = T::c(r[(i, j)]);
        }
    }
    m
}

#[inline(always)]
pub(crate) fn mat_vec<T: Real>(m: &[[T; 3]; 3], v: V3<T>) -> V3<T> {
    [dot(m[0], v), dot(m[1], v), dot(m[2], v)]
}

#[inline(always)]
pub(crate) fn mat_t_vec<T: Real>(m: &[[T; 3]; 3], v: V3<T>) -> V3<T> {
    [
        m[0][0] * v[0] + m[1][0] * v[1] + m[2][0] * v[2],
        m[0][1] * v[0] + m[1][1] * v[1] + m[2][1] * v[2],
        m[0][2] * v[0] + m[1][2] * v[1] + m[2][2] * v[2],
    ]
}
