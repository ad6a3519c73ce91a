//! Adam (Kingma & Ba 2015) over one flat parameter vector, with the paper's step
//! schedule (learning rate × `decay` every `every` iterations, paper §5.2).

/// Adam state for `n` parameters.
#[derive(Clone, Debug)]
pub struct Adam {
    m: Vec<f64>,
    v: Vec<f64>,
    t: i32,
    pub beta1: f64,
    pub beta2: f64,
    pub eps: f64,
}

impl Adam {
    pub fn new(n: usize) -> Self {
        Adam { m: vec![0.0; n], v: vec![0.0; n], t: 0, beta1: 0.9, beta2: 0.999, eps: 1e-8 }
    }

    /// One step `x -= lr · m̂ / (√v̂ + ε)`, each parameter's step scaled by `scale[i]`
    /// (the parameter's natural unit: a step of 1 moves it by `scale[i]`).
    pub fn step(&mut self, x: &mut [f64], grad: &[f64], lr: f64, scale: &[f64]) {
        self.t += 1;
        let b1t = 1.0 - self.beta1.powi(self.t);
        let b2t = 1.0 - self.beta2.powi(self.t);
        for i in 0..x.len() {
            // Gradient w.r.t. the scaled parameter u = x / scale.
            let g = grad[i] * scale[i];
            self.m[i] = self.beta1 * self.m[i] + (1.0 - self.beta1) * g;
            self.v[i] = self.beta2 * self.v[i] + (1.0 - self.beta2) * g * g;
            let mh = self.m[i] / b1t;
            let vh = self.v[i] / b2t;
            x[i] -= lr * scale[i] * mh / (vh.sqrt() + self.eps);
        }
    }
}

/// The learning rate of iteration `it` (0-based): `lr · decay^⌊it / every⌋`.
pub fn scheduled_lr(lr: f64, decay: f64, every: usize, it: usize) -> f64 {
    lr * decay.powi((it / every.max(1)) as i32)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn minimises_a_quadratic() {
        // f(x) = Σ a_i (x_i − c_i)², badly scaled.
        let a = [1.0, 100.0, 0.01];
        let c = [1.0, -2.0, 3.0];
        let mut x = vec![0.0; 3];
        let mut opt = Adam::new(3);
        for it in 0..600 {
            let g: Vec<f64> = (0..3).map(|i| 2.0 * a[i] * (x[i] - c[i])).collect();
            opt.step(&mut x, &g, scheduled_lr(0.1, 0.9, 50, it), &[1.0; 3]);
        }
        for i in 0..3 {
            assert!((x[i] - c[i]).abs() < 0.05, "x = {x:?}");
        }
        assert_eq!(scheduled_lr(0.05, 0.9, 10, 25), 0.05 * 0.81);
    }
}
