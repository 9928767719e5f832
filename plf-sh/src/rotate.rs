//! Rotating SH coefficients between frames, exactly, by quadrature.
//!
//! A rotation maps each band l onto itself, so a function of order L stays of order L, and its
//! coefficients in a new frame are its projection there: C'_i = integral f(R^T d) Y_i(d) dd. A
//! product rule (Gauss-Legendre in z with L + 1 nodes, times 2L + 2 uniform angles) integrates
//! polynomials of degree 2L exactly, so the projection is exact to rounding.

use crate::basis::{ShBasis, sh_count};

/// Gauss-Legendre nodes and weights on [-1, 1] (Newton's method on P_n, to machine precision).
pub(crate) fn gauss_legendre(n: usize) -> (Vec<f64>, Vec<f64>) {
    let mut x = vec![0.0; n];
    let mut w = vec![0.0; n];
    for i in 0..n {
        let mut t = (std::f64::consts::PI * (i as f64 + 0.75) / (n as f64 + 0.5)).cos();
        let mut dp = 1.0;
        for _ in 0..100 {
            let (mut p0, mut p1) = (1.0, t);
            for k in 2..=n {
                let p2 = ((2 * k - 1) as f64 * t * p1 - (k - 1) as f64 * p0) / k as f64;
                p0 = p1;
                p1 = p2;
            }
            dp = n as f64 * (t * p1 - p0) / (t * t - 1.0);
            let step = p1 / dp;
            t -= step;
            if step.abs() < 1e-16 {
                break;
            }
        }
        x[i] = t;
        w[i] = 2.0 / ((1.0 - t * t) * dp * dp);
    }
    (x, w)
}

/// Exact rotation of SH coefficients of one order (any number of channels).
#[derive(Debug, Clone)]
pub struct ShRotation {
    order: usize,
    /// Quadrature directions (target frame) and weights.
    nodes: Vec<([f64; 3], f64)>,
    /// Basis at each node, node after node.
    basis_at_nodes: Vec<f64>,
    basis: ShBasis<f64>,
}

impl ShRotation {
    /// Rotation machinery for order `order`.
    pub fn new(order: usize) -> Self {
        let (zs, wz) = gauss_legendre(order + 1);
        let nphi = 2 * order + 2;
        let mut nodes = Vec::with_capacity(zs.len() * nphi);
        for (z, w) in zs.iter().zip(&wz) {
            let r = (1.0 - z * z).max(0.0).sqrt();
            for j in 0..nphi {
                let phi = std::f64::consts::TAU * (j as f64 + 0.5) / nphi as f64;
                nodes.push((
                    [r * phi.cos(), r * phi.sin(), *z],
                    w * std::f64::consts::TAU / nphi as f64,
                ));
            }
        }
        let basis = ShBasis::<f64>::new(order);
        let nc = sh_count(order);
        let mut basis_at_nodes = vec![0.0; nodes.len() * nc];
        for (k, (d, _)) in nodes.iter().enumerate() {
            basis.eval(*d, &mut basis_at_nodes[k * nc..(k + 1) * nc]);
        }
        Self {
            order,
            nodes,
            basis_at_nodes,
            basis,
        }
    }

    /// Coefficients in the target frame of the function whose coefficients in the source frame
    /// are `coeffs`; `to_source` maps a target-frame direction to source-frame coordinates
    /// (for local -> world: d_world -> (d.t, d.b, d.n)).
    ///
    /// # Panics
    /// When `coeffs` holds fewer than (order + 1)^2 values.
    pub fn rotate(&self, coeffs: &[f64], to_source: impl Fn([f64; 3]) -> [f64; 3]) -> Vec<f64> {
        let nc = sh_count(self.order);
        let mut y = vec![0.0; nc];
        let mut out = vec![0.0; nc];
        for (k, (d, w)) in self.nodes.iter().enumerate() {
            self.basis.eval(to_source(*d), &mut y);
            let f: f64 = y.iter().zip(&coeffs[..nc]).map(|(a, b)| a * b).sum();
            for (o, b) in out
                .iter_mut()
                .zip(&self.basis_at_nodes[k * nc..(k + 1) * nc])
            {
                *o += w * f * b;
            }
        }
        out
    }
}
