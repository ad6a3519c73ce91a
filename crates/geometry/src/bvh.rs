//! Exact closest-point queries on a triangle mesh: a bounding-volume hierarchy
//! (median split on the longest axis, ≤ 4 triangles per leaf) with branch-and-bound
//! search, and Ericson's closest-point-on-triangle ("Real-Time Collision
//! Detection", §5.1.5).

type V3 = [f64; 3];

#[inline]
fn sub(a: V3, b: V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
#[inline]
fn dot(a: V3, b: V3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
#[inline]
fn cross(a: V3, b: V3) -> V3 {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

fn add_scaled(a: V3, b: V3, s: f64) -> V3 {
    [a[0] + b[0] * s, a[1] + b[1] * s, a[2] + b[2] * s]
}

/// The point of triangle (a, b, c) closest to p.
pub fn closest_point_on_triangle(p: V3, a: V3, b: V3, c: V3) -> V3 {
    let ab = sub(b, a);
    let ac = sub(c, a);
    let ap = sub(p, a);
    let d1 = dot(ab, ap);
    let d2 = dot(ac, ap);
    if d1 <= 0.0 && d2 <= 0.0 {
        return a;
    }
    let bp = sub(p, b);
    let d3 = dot(ab, bp);
    let d4 = dot(ac, bp);
    if d3 >= 0.0 && d4 <= d3 {
        return b;
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let v = d1 / (d1 - d3);
        return add_scaled(a, ab, v);
    }
    let cp = sub(p, c);
    let d5 = dot(ab, cp);
    let d6 = dot(ac, cp);
    if d6 >= 0.0 && d5 <= d6 {
        return c;
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let w = d2 / (d2 - d6);
        return add_scaled(a, ac, w);
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return add_scaled(b, sub(c, b), w);
    }
    let denom = 1.0 / (va + vb + vc);
    if !denom.is_finite() {
        // Degenerate triangle: the nearest of its vertices.
        let mut best = a;
        for q in [b, c] {
            if dot(sub(p, q), sub(p, q)) < dot(sub(p, best), sub(p, best)) {
                best = q;
            }
        }
        return best;
    }
    let v = vb * denom;
    let w = vc * denom;
    add_scaled(add_scaled(a, ab, v), ac, w)
}

#[derive(Clone, Copy, Debug)]
struct Node {
    lo: V3,
    hi: V3,
    /// Leaf: `start..start+count` in `order`; inner: children `left` and `left + 1`? (no: explicit)
    start: u32,
    count: u32,
    left: u32,
    right: u32,
}

/// A closest-point structure over a mesh.
#[derive(Debug, Clone)]
pub struct MeshBvh {
    verts: Vec<V3>,
    tris: Vec<[u32; 3]>,
    order: Vec<u32>,
    nodes: Vec<Node>,
}

/// The answer of a closest-point query.
#[derive(Clone, Copy, Debug)]
pub struct Closest {
    pub point: V3,
    pub distance: f64,
    pub triangle: u32,
}

impl MeshBvh {
    /// Builds over `positions` / `triangles` (invalid indices are skipped).
    pub fn new(positions: &[[f32; 3]], triangles: &[[u32; 3]]) -> Self {
        let verts: Vec<V3> = positions.iter().map(|p| [p[0] as f64, p[1] as f64, p[2] as f64]).collect();
        let n = verts.len() as u32;
        let tris: Vec<[u32; 3]> = triangles.iter().copied().filter(|t| t.iter().all(|&i| i < n)).collect();
        let centroids: Vec<V3> = tris
            .iter()
            .map(|t| {
                let (a, b, c) = (verts[t[0] as usize], verts[t[1] as usize], verts[t[2] as usize]);
                [(a[0] + b[0] + c[0]) / 3.0, (a[1] + b[1] + c[1]) / 3.0, (a[2] + b[2] + c[2]) / 3.0]
            })
            .collect();
        let mut bvh = MeshBvh { verts, tris, order: (0..centroids.len() as u32).collect(), nodes: vec![] };
        if !bvh.tris.is_empty() {
            let len = bvh.order.len();
            bvh.build(0, len, &centroids);
        }
        bvh
    }

    fn bounds(&self, start: usize, end: usize) -> (V3, V3) {
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        for &t in &self.order[start..end] {
            for &v in &self.tris[t as usize] {
                let p = self.verts[v as usize];
                for a in 0..3 {
                    lo[a] = lo[a].min(p[a]);
                    hi[a] = hi[a].max(p[a]);
                }
            }
        }
        (lo, hi)
    }

    fn build(&mut self, start: usize, end: usize, centroids: &[V3]) -> u32 {
        let (lo, hi) = self.bounds(start, end);
        let id = self.nodes.len() as u32;
        self.nodes.push(Node { lo, hi, start: start as u32, count: (end - start) as u32, left: 0, right: 0 });
        if end - start <= 4 {
            return id;
        }
        let ext = sub(hi, lo);
        let axis = if ext[0] >= ext[1] && ext[0] >= ext[2] {
            0
        } else if ext[1] >= ext[2] {
            1
        } else {
            2
        };
        let mid = (start + end) / 2;
        self.order[start..end].select_nth_unstable_by(mid - start, |&a, &b| {
            centroids[a as usize][axis].total_cmp(&centroids[b as usize][axis])
        });
        let l = self.build(start, mid, centroids);
        let r = self.build(mid, end, centroids);
        let node = &mut self.nodes[id as usize];
        node.count = 0;
        node.left = l;
        node.right = r;
        id
    }

    fn box_dist2(n: &Node, p: V3) -> f64 {
        let mut d = 0.0;
        for a in 0..3 {
            let v = if p[a] < n.lo[a] {
                n.lo[a] - p[a]
            } else if p[a] > n.hi[a] {
                p[a] - n.hi[a]
            } else {
                0.0
            };
            d += v * v;
        }
        d
    }

    /// The unit normal of triangle `t` (zero when degenerate).
    pub fn triangle_normal(&self, t: u32) -> [f64; 3] {
        let Some(tri) = self.tris.get(t as usize) else { return [0.0; 3] };
        let (a, b, c) = (self.verts[tri[0] as usize], self.verts[tri[1] as usize], self.verts[tri[2] as usize]);
        let (u, v) = (sub(b, a), sub(c, a));
        let n = [u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]];
        let l = dot(n, n).sqrt();
        if l > 0.0 {
            [n[0] / l, n[1] / l, n[2] / l]
        } else {
            [0.0; 3]
        }
    }

    /// The closest surface point to `p`, `None` for an empty mesh.
    pub fn closest(&self, p: V3) -> Option<Closest> {
        if self.nodes.is_empty() {
            return None;
        }
        let mut best = Closest { point: p, distance: f64::INFINITY, triangle: u32::MAX };
        let mut best2 = f64::INFINITY;
        let mut stack: Vec<u32> = Vec::with_capacity(64);
        stack.push(0);
        while let Some(id) = stack.pop() {
            let n = &self.nodes[id as usize];
            if Self::box_dist2(n, p) >= best2 {
                continue;
            }
            if n.count > 0 {
                for &t in &self.order[n.start as usize..(n.start + n.count) as usize] {
                    let tri = self.tris[t as usize];
                    let q = closest_point_on_triangle(
                        p,
                        self.verts[tri[0] as usize],
                        self.verts[tri[1] as usize],
                        self.verts[tri[2] as usize],
                    );
                    let d = sub(p, q);
                    let d2 = dot(d, d);
                    if d2 < best2 {
                        best2 = d2;
                        best = Closest { point: q, distance: 0.0, triangle: t };
                    }
                }
            } else {
                let (l, r) = (n.left, n.right);
                let dl = Self::box_dist2(&self.nodes[l as usize], p);
                let dr = Self::box_dist2(&self.nodes[r as usize], p);
                // Visit the nearer child first (pushed last).
                if dl < dr {
                    stack.push(r);
                    stack.push(l);
                } else {
                    stack.push(l);
                    stack.push(r);
                }
            }
        }
        best.distance = best2.sqrt();
        Some(best)
    }

    /// Whether the ray `origin + s·dir` (s in (0, `max_s`]) hits a triangle: the
    /// slab test on the boxes, Möller–Trumbore on the triangles.
    pub fn ray_hits(&self, origin: V3, dir: V3, max_s: f64) -> bool {
        self.ray_hit(origin, dir, max_s).is_some()
    }

    /// A hit of [`Self::ray_hits`] (not necessarily the nearest): `(s, triangle)`.
    pub fn ray_hit(&self, origin: V3, dir: V3, max_s: f64) -> Option<(f64, u32)> {
        if self.nodes.is_empty() {
            return None;
        }
        let inv = [1.0 / dir[0], 1.0 / dir[1], 1.0 / dir[2]];
        let box_hit = |n: &Node| {
            let (mut t0, mut t1) = (0.0f64, max_s);
            for a in 0..3 {
                let (mut lo, mut hi) = ((n.lo[a] - origin[a]) * inv[a], (n.hi[a] - origin[a]) * inv[a]);
                if lo > hi {
                    std::mem::swap(&mut lo, &mut hi);
                }
                // NaN (a zero direction component on the slab's plane) keeps the bounds.
                if lo > t0 {
                    t0 = lo;
                }
                if hi < t1 {
                    t1 = hi;
                }
            }
            t0 <= t1
        };
        let mut stack: Vec<u32> = Vec::with_capacity(64);
        stack.push(0);
        while let Some(id) = stack.pop() {
            let n = &self.nodes[id as usize];
            if !box_hit(n) {
                continue;
            }
            if n.count == 0 {
                stack.push(n.left);
                stack.push(n.right);
                continue;
            }
            for &t in &self.order[n.start as usize..(n.start + n.count) as usize] {
                let tri = self.tris[t as usize];
                let (a, b, c) = (self.verts[tri[0] as usize], self.verts[tri[1] as usize], self.verts[tri[2] as usize]);
                let (e1, e2) = (sub(b, a), sub(c, a));
                let pv = cross(dir, e2);
                let det = dot(e1, pv);
                if det.abs() < 1e-18 {
                    continue;
                }
                let tv = sub(origin, a);
                let u = dot(tv, pv) / det;
                if !(0.0..=1.0).contains(&u) {
                    continue;
                }
                let qv = cross(tv, e1);
                let v = dot(dir, qv) / det;
                if v < 0.0 || u + v > 1.0 {
                    continue;
                }
                let s = dot(e2, qv) / det;
                if s > 0.0 && s <= max_s {
                    return Some((s, t));
                }
            }
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_brute_force() {
        // A bumpy grid surface.
        let n = 20;
        let mut pos = vec![];
        for j in 0..n {
            for i in 0..n {
                let (x, y) = (i as f32 * 0.01, j as f32 * 0.01);
                pos.push([x, y, (x * 40.0).sin() * 0.005 + (y * 31.0).cos() * 0.004]);
            }
        }
        let mut tris = vec![];
        for j in 0..n - 1 {
            for i in 0..n - 1 {
                let a = (j * n + i) as u32;
                tris.push([a, a + 1, a + n as u32]);
                tris.push([a + 1, a + n as u32 + 1, a + n as u32]);
            }
        }
        let bvh = MeshBvh::new(&pos, &tris);
        let mut s = 12345u64;
        let mut rnd = || {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        for _ in 0..200 {
            let p = [rnd() * 0.25 - 0.03, rnd() * 0.25 - 0.03, rnd() * 0.06 - 0.03];
            let got = bvh.closest(p).map(|c| c.distance).unwrap_or(f64::NAN);
            let mut want = f64::INFINITY;
            for t in &tris {
                let f = |i: u32| {
                    let v = pos[i as usize];
                    [v[0] as f64, v[1] as f64, v[2] as f64]
                };
                let q = closest_point_on_triangle(p, f(t[0]), f(t[1]), f(t[2]));
                want = want.min(dot(sub(p, q), sub(p, q)).sqrt());
            }
            assert!((got - want).abs() < 1e-12, "{got} vs {want}");
        }
    }

    #[test]
    fn rays_hit_what_lies_in_their_way() {
        // One triangle in the plane z = 1.
        let bvh = MeshBvh::new(&[[-1.0, -1.0, 1.0], [1.0, -1.0, 1.0], [0.0, 1.0, 1.0]], &[[0, 1, 2]]);
        assert!(bvh.ray_hits([0.0, 0.0, 0.0], [0.0, 0.0, 1.0], 10.0));
        assert!(!bvh.ray_hits([0.0, 0.0, 0.0], [0.0, 0.0, 1.0], 0.5), "beyond max_s");
        assert!(!bvh.ray_hits([0.0, 0.0, 0.0], [0.0, 0.0, -1.0], 10.0), "behind the origin");
        assert!(!bvh.ray_hits([3.0, 0.0, 0.0], [0.0, 0.0, 1.0], 10.0), "beside the triangle");
        assert!(bvh.ray_hits([0.0, -3.0, 0.0], [0.0, 3.0, 1.0], 10.0), "oblique");
        assert!(!MeshBvh::new(&[], &[]).ray_hits([0.0; 3], [0.0, 0.0, 1.0], 1.0));
    }
}
