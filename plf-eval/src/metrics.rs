//! Accuracy metrics (`docs/CONVENTIONS.md` section 7): the headline PSNR on display values clamped to
//! [0, 1] with peak 1.0; beside it, PSNR on linear values (clamped, peak 1.0) and RMSE of the
//! field's own values (unclamped); and SSIM of rendered images.

use image::RgbaImage;
use plf_color::{ColorEncoding, display_from_u8};

/// PSNR in dB of a mean squared error with peak 1.0; infinite for zero error.
pub fn psnr_from_mse(mse: f64) -> f64 {
    if mse <= 0.0 {
        f64::INFINITY
    } else {
        -10.0 * mse.log10()
    }
}

/// Running sums over (estimate, truth) colour pairs given in one encoding: squared errors of
/// display values (clamped), of linear values (clamped) and of the values as given (unclamped).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ErrorSums {
    /// The encoding of the pairs added.
    pub encoding: ColorEncoding,
    /// Sum of squared differences of display values clamped to [0, 1].
    pub se_display: f64,
    /// Sum of squared differences of linear values clamped to [0, 1].
    pub se_linear: f64,
    /// Sum of squared unclamped differences of the values as given.
    pub se: f64,
    /// Channel values summed.
    pub n: u64,
}

impl ErrorSums {
    /// Empty sums for pairs in `encoding`.
    pub fn new(encoding: ColorEncoding) -> Self {
        Self {
            encoding,
            ..Self::default()
        }
    }

    /// Add one (estimate, truth) colour pair, both in this sum's encoding.
    pub fn add(&mut self, est: [f32; 3], truth: [f32; 3]) {
        let e = self.encoding;
        let clamp = |c: [f32; 3]| c.map(|v| v.clamp(0.0, 1.0));
        let (ed, td) = (clamp(e.to_display(est)), clamp(e.to_display(truth)));
        let (el, tl) = (clamp(e.to_linear(est)), clamp(e.to_linear(truth)));
        for k in 0..3 {
            let d = f64::from(est[k]) - f64::from(truth[k]);
            let dd = f64::from(ed[k]) - f64::from(td[k]);
            let dl = f64::from(el[k]) - f64::from(tl[k]);
            self.se += d * d;
            self.se_display += dd * dd;
            self.se_linear += dl * dl;
        }
        self.n += 3;
    }

    /// Merge another set of sums (of the same encoding).
    pub fn merge(&mut self, o: &ErrorSums) {
        self.se += o.se;
        self.se_display += o.se_display;
        self.se_linear += o.se_linear;
        self.n += o.n;
    }

    fn psnr(&self, se: f64) -> f64 {
        if self.n == 0 {
            f64::NAN
        } else {
            psnr_from_mse(se / self.n as f64)
        }
    }

    /// The headline PSNR: display values clamped to [0, 1], peak 1.0, dB; infinite when
    /// identical, NaN when empty.
    pub fn psnr_db(&self) -> f64 {
        self.psnr(self.se_display)
    }

    /// PSNR of linear values clamped to [0, 1], peak 1.0, dB.
    pub fn psnr_linear_db(&self) -> f64 {
        self.psnr(self.se_linear)
    }

    /// RMSE of the values as given (the field's encoding), unclamped; NaN when empty.
    pub fn rmse(&self) -> f64 {
        if self.n == 0 {
            f64::NAN
        } else {
            (self.se / self.n as f64).sqrt()
        }
    }
}

/// An image's display values composited over black by its alpha, per channel, row-major.
fn planes(img: &RgbaImage) -> [Vec<f64>; 3] {
    let mut out: [Vec<f64>; 3] = Default::default();
    for p in img.pixels() {
        let a = f64::from(display_from_u8(p.0[3]));
        for (k, o) in out.iter_mut().enumerate() {
            o.push(f64::from(display_from_u8(p.0[k])) * a);
        }
    }
    out
}

/// The SSIM window: 11 x 11 Gaussian with sigma 1.5, separable (Wang et al. 2004).
const SSIM_RADIUS: usize = 5;

fn gaussian_taps() -> [f64; 2 * SSIM_RADIUS + 1] {
    let mut t = [0.0; 2 * SSIM_RADIUS + 1];
    for (i, v) in t.iter_mut().enumerate() {
        let x = i as f64 - SSIM_RADIUS as f64;
        *v = (-x * x / (2.0 * 1.5 * 1.5)).exp();
    }
    let s: f64 = t.iter().sum();
    t.map(|v| v / s)
}

/// The window means of a plane over the valid region (every window inside the image).
fn filter(p: &[f64], w: usize, h: usize, taps: &[f64]) -> Vec<f64> {
    let r = SSIM_RADIUS;
    let (ow, oh) = (w - 2 * r, h - 2 * r);
    let mut rows = vec![0.0; ow * h];
    for y in 0..h {
        for x in 0..ow {
            rows[y * ow + x] = taps
                .iter()
                .enumerate()
                .map(|(i, t)| t * p[y * w + x + i])
                .sum();
        }
    }
    let mut out = vec![0.0; ow * oh];
    for y in 0..oh {
        for x in 0..ow {
            out[y * ow + x] = taps
                .iter()
                .enumerate()
                .map(|(i, t)| t * rows[(y + i) * ow + x])
                .sum();
        }
    }
    out
}

/// SSIM (Wang, Bovik, Sheikh, Simoncelli 2004) of two images of one size, as image-based
/// papers report it: display values in [0, 1] composited over black by alpha, an 11 x 11
/// Gaussian window with sigma 1.5, K1 = 0.01, K2 = 0.03, L = 1, the mean over every window
/// inside the image and over R, G and B. 1 for identical images; `None` when the sizes differ
/// or an image is smaller than the window.
pub fn ssim(a: &RgbaImage, b: &RgbaImage) -> Option<f64> {
    let (w, h) = (a.width() as usize, a.height() as usize);
    if (w, h) != (b.width() as usize, b.height() as usize)
        || w <= 2 * SSIM_RADIUS
        || h <= 2 * SSIM_RADIUS
    {
        return None;
    }
    let taps = gaussian_taps();
    let (c1, c2) = (0.01f64.powi(2), 0.03f64.powi(2));
    let (pa, pb) = (planes(a), planes(b));
    let mut total = 0.0;
    let mut count = 0usize;
    for k in 0..3 {
        let (x, y) = (&pa[k], &pb[k]);
        let prod = |u: &[f64], v: &[f64]| u.iter().zip(v).map(|(p, q)| p * q).collect::<Vec<_>>();
        let mx = filter(x, w, h, &taps);
        let my = filter(y, w, h, &taps);
        let sxx = filter(&prod(x, x), w, h, &taps);
        let syy = filter(&prod(y, y), w, h, &taps);
        let sxy = filter(&prod(x, y), w, h, &taps);
        for i in 0..mx.len() {
            let (ux, uy) = (mx[i], my[i]);
            let vx = sxx[i] - ux * ux;
            let vy = syy[i] - uy * uy;
            let cxy = sxy[i] - ux * uy;
            total += ((2.0 * ux * uy + c1) * (2.0 * cxy + c2))
                / ((ux * ux + uy * uy + c1) * (vx + vy + c2));
            count += 1;
        }
    }
    Some(total / count as f64)
}

/// One rendered view scored against its photograph: PSNR of display values within the
/// foreground both cover, SSIM over the whole image (both composited over black), and how much
/// of the photograph's foreground the render covers (its holes).
#[derive(Debug, Clone, serde::Serialize)]
pub struct ImageScore {
    /// The photograph (or, for a scene, the camera index).
    pub image: String,
    /// PSNR, display values, peak 1, dB (`None` when no pixel is covered by both).
    pub psnr_db: Option<f64>,
    /// SSIM (`None` when the image is smaller than the 11 x 11 window).
    pub ssim: Option<f64>,
    /// Share of the photograph's foreground pixels (alpha >= 128) the render covers, in [0, 1]
    /// (`None` when the photograph has no foreground).
    pub coverage: Option<f64>,
}

impl ImageScore {
    /// Score `render` against `truth` (same size).
    pub fn new(image: String, render: &RgbaImage, truth: &RgbaImage) -> Self {
        let (_, psnr) = crate::render::error_image(render, truth, 1.0);
        Self {
            image,
            psnr_db: psnr.is_finite().then_some(psnr),
            ssim: ssim(render, truth),
            coverage: coverage(render, truth),
        }
    }
}

/// Share of `truth`'s foreground pixels (alpha >= 128) that `render` covers too (same size), or
/// `None` when `truth` has no foreground.
pub fn coverage(render: &RgbaImage, truth: &RgbaImage) -> Option<f64> {
    let (mut fg, mut covered) = (0u64, 0u64);
    for (r, t) in render.pixels().zip(truth.pixels()) {
        if t.0[3] >= 128 {
            fg += 1;
            covered += u64::from(r.0[3] >= 128);
        }
    }
    (fg > 0).then(|| covered as f64 / fg as f64)
}

/// A Markdown table of image scores with their means.
pub fn image_table(scores: &[ImageScore]) -> String {
    let mut t =
        String::from("| image | PSNR dB (display) | SSIM | coverage % |\n|---|---:|---:|---:|\n");
    let f = |v: Option<f64>, d: usize| v.map_or_else(|| "-".into(), |v| format!("{v:.d$}"));
    let pct = |s: &ImageScore| s.coverage.map(|c| 100.0 * c);
    for s in scores {
        t.push_str(&format!(
            "| {} | {} | {} | {} |\n",
            s.image,
            f(s.psnr_db, 2),
            f(s.ssim, 4),
            f(pct(s), 1)
        ));
    }
    t.push_str(&format!(
        "| mean | {} | {} | {} |\n",
        f(mean_of(scores, |s| s.psnr_db), 2),
        f(mean_of(scores, |s| s.ssim), 4),
        f(mean_of(scores, pct), 1)
    ));
    t
}

/// The mean of a score over the images that have it.
pub fn mean_of(scores: &[ImageScore], f: impl Fn(&ImageScore) -> Option<f64>) -> Option<f64> {
    let v: Vec<f64> = scores.iter().filter_map(f).collect();
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

/// A figure for JSON: the number, `"inf"` for +infinity (an exact reconstruction), else null.
pub fn finite_or_null(x: f64) -> serde_json::Value {
    if x.is_finite() {
        serde_json::json!(x)
    } else if x == f64::INFINITY {
        serde_json::json!("inf")
    } else {
        serde_json::Value::Null
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sums() -> ErrorSums {
        ErrorSums::new(ColorEncoding::Display)
    }

    #[test]
    fn identical_values_give_infinite_psnr() {
        let mut s = sums();
        s.add([0.2, 0.4, 0.6], [0.2, 0.4, 0.6]);
        assert_eq!(s.psnr_db(), f64::INFINITY);
        assert_eq!(s.psnr_linear_db(), f64::INFINITY);
        assert_eq!(s.rmse(), 0.0);
    }

    #[test]
    fn a_constant_offset_gives_the_known_psnr() {
        // Offset 0.1 everywhere: MSE = 0.01, PSNR = 20 dB, RMSE = 0.1.
        let mut s = sums();
        for i in 0..100 {
            let v = 0.3 + 0.004 * i as f32;
            s.add([v + 0.1; 3], [v; 3]);
        }
        assert!((s.psnr_db() - 20.0).abs() < 1e-4, "{}", s.psnr_db());
        assert!((s.rmse() - 0.1).abs() < 1e-6);
    }

    #[test]
    fn psnr_clamps_and_rmse_does_not() {
        let mut s = sums();
        s.add([3.0, 1.0, 1.0], [1.0, 1.0, 1.0]);
        assert_eq!(s.psnr_db(), f64::INFINITY, "both clamp to 1");
        assert!((s.rmse() - (4.0f64 / 3.0).sqrt()).abs() < 1e-12);
    }

    #[test]
    fn display_and_linear_psnr_weigh_dark_errors_differently() {
        // The same display error of 0.05 near black is a far smaller error in linear light.
        let mut s = sums();
        s.add([0.10; 3], [0.05; 3]);
        assert!((s.psnr_db() - 26.0206).abs() < 1e-3, "{}", s.psnr_db());
        assert!(
            s.psnr_linear_db() > s.psnr_db() + 10.0,
            "{}",
            s.psnr_linear_db()
        );
        // Linear pairs are scored in display values for the headline.
        let mut l = ErrorSums::new(ColorEncoding::Linear);
        let lin = |v: f32| plf_color::srgb_to_linear(v);
        l.add([lin(0.10); 3], [lin(0.05); 3]);
        assert!((l.psnr_db() - s.psnr_db()).abs() < 1e-3);
    }

    fn image(w: u32, h: u32, f: impl Fn(u32, u32) -> [u8; 3]) -> RgbaImage {
        RgbaImage::from_fn(w, h, |x, y| {
            let c = f(x, y);
            image::Rgba([c[0], c[1], c[2], 255])
        })
    }

    #[test]
    fn ssim_of_an_image_with_itself_is_one() {
        let a = image(40, 30, |x, y| {
            [(x * 6) as u8, (y * 8) as u8, ((x * y) % 255) as u8]
        });
        let s = ssim(&a, &a).unwrap();
        assert!((s - 1.0).abs() < 1e-12, "{s}");
    }

    #[test]
    fn ssim_of_flat_images_is_the_luminance_term() {
        // Both images constant: variances and covariance vanish, so SSIM is exactly the
        // luminance comparison (2 a b + C1) / (a^2 + b^2 + C1).
        // The values as the images hold them (8-bit, read as f32).
        let (a, b) = (
            f64::from(display_from_u8(51)),
            f64::from(display_from_u8(153)),
        );
        let ia = image(20, 20, |_, _| [51; 3]);
        let ib = image(20, 20, |_, _| [153; 3]);
        let c1 = 1e-4;
        let want = (2.0 * a * b + c1) / (a * a + b * b + c1);
        let got = ssim(&ia, &ib).unwrap();
        assert!((got - want).abs() < 1e-12, "{got} vs {want}");
    }

    #[test]
    fn ssim_of_an_inverted_pattern_is_negative_and_of_a_sized_mismatch_is_none() {
        // A zero-mean pattern against its negation about the same mean: the structure term is
        // -1 (up to the constants), so SSIM is close to -1.
        let a = image(32, 32, |x, y| [if (x + y) % 2 == 0 { 200 } else { 56 }; 3]);
        let b = image(32, 32, |x, y| [if (x + y) % 2 == 0 { 56 } else { 200 }; 3]);
        let s = ssim(&a, &b).unwrap();
        assert!(s < -0.9, "{s}");
        assert!(ssim(&a, &image(31, 32, |_, _| [0; 3])).is_none());
        assert!(ssim(&image(8, 8, |_, _| [0; 3]), &image(8, 8, |_, _| [0; 3])).is_none());
    }
}
