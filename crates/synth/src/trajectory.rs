//! The head-turn trajectory: front → left (~40° yaw) → right → front → up (~25°
//! pitch) → front, with jitter and a slowly varying distance (0.35–0.6 m).

use hifihead_core::{Pose, TriMesh};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// (time fraction, yaw°, pitch°) keyframes; yaw > 0 turns the nose to the subject's left.
const KEYS: [(f64, f64, f64); 6] =
    [(0.0, 0.0, 0.0), (0.2, 40.0, 0.0), (0.55, -40.0, 0.0), (0.7, 0.0, 0.0), (0.85, 0.0, 25.0), (1.0, 0.0, 0.0)];

/// The head's state in one frame.
#[derive(Clone, Copy, Debug)]
pub struct State {
    pub yaw_deg: f64,
    pub pitch_deg: f64,
    pub roll_deg: f64,
    /// Camera-to-face distance (the pivot sits 9 cm behind the face).
    pub distance_m: f64,
    /// Lateral offset of the head centre in the camera frame (x right, y down).
    pub offset_m: [f64; 2],
}

/// A seeded trajectory over `frames` frames.
#[derive(Clone, Debug)]
pub struct Trajectory {
    frames: usize,
    yaw_scale: f64,
    pitch_scale: f64,
    phase: [f64; 5],
    base_distance: f64,
}

/// The rotation pivot of a head mesh: the centre of its bounding box.
pub fn pivot_of(mesh: &TriMesh) -> [f64; 3] {
    match mesh.bounds() {
        Some((lo, hi)) => [0.5 * (lo[0] + hi[0]) as f64, 0.5 * (lo[1] + hi[1]) as f64, 0.5 * (lo[2] + hi[2]) as f64],
        None => [0.0; 3],
    }
}

fn smoothstep(x: f64) -> f64 {
    let x = x.clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
}

impl Trajectory {
    pub fn new(seed: u64, frames: usize) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x7EA1_EC70);
        Trajectory {
            frames,
            yaw_scale: rng.gen_range(0.9..1.1),
            pitch_scale: rng.gen_range(0.85..1.1),
            phase: [0.0; 5].map(|_| rng.gen_range(0.0..std::f64::consts::TAU)),
            base_distance: rng.gen_range(0.38..0.47),
        }
    }

    pub fn state(&self, i: usize) -> State {
        let t = if self.frames > 1 { i as f64 / (self.frames - 1) as f64 } else { 0.0 };
        let k = KEYS.iter().rposition(|k| k.0 <= t).unwrap_or(0).min(KEYS.len() - 2);
        let (a, b) = (KEYS[k], KEYS[k + 1]);
        let s = smoothstep((t - a.0) / (b.0 - a.0));
        let tau = std::f64::consts::TAU;
        let p = &self.phase;
        let yaw = (a.1 + (b.1 - a.1) * s) * self.yaw_scale + 1.5 * (tau * 3.1 * t + p[0]).sin();
        let pitch = (a.2 + (b.2 - a.2) * s) * self.pitch_scale + 1.0 * (tau * 2.3 * t + p[1]).sin();
        let roll = 3.0 * (tau * 1.3 * t + p[2]).sin();
        let distance = (self.base_distance + 0.04 * (tau * 0.8 * t + p[3]).sin()).clamp(0.35, 0.58);
        let offset = [0.012 * (tau * 0.9 * t + p[4]).sin(), 0.01 * (tau * 0.6 * t + p[3]).cos()];
        State { yaw_deg: yaw, pitch_deg: pitch, roll_deg: roll, distance_m: distance, offset_m: offset }
    }
}

/// `camera_from_head` putting `pivot` (head frame) at (offset, distance + 0.09 m).
pub fn camera_from_head(st: &State, pivot: [f64; 3]) -> Pose {
    let r = Pose::head_from_yaw_pitch_roll_deg(st.yaw_deg, st.pitch_deg, st.roll_deg, [0.0; 3]);
    let rp = r.transform_point(pivot);
    let target = [st.offset_m[0], st.offset_m[1], st.distance_m + 0.09];
    Pose::new(r.rotation, [target[0] - rp[0], target[1] - rp[1], target[2] - rp[2]])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn visits_all_groups() {
        let t = Trajectory::new(3, 250);
        let yaws: Vec<f64> = (0..250).map(|i| t.state(i).yaw_deg).collect();
        let pitches: Vec<f64> = (0..250).map(|i| t.state(i).pitch_deg).collect();
        assert!(yaws.iter().cloned().fold(f64::MIN, f64::max) > 33.0);
        assert!(yaws.iter().cloned().fold(f64::MAX, f64::min) < -33.0);
        assert!(pitches.iter().cloned().fold(f64::MIN, f64::max) > 20.0);
        assert!(yaws[0].abs() < 3.0 && yaws[249].abs() < 3.0);
        for i in 0..250 {
            let d = t.state(i).distance_m;
            assert!((0.35..=0.6).contains(&d));
        }
    }
}
