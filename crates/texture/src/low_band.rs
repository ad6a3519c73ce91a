//! `full`'s photo low band: the tone the photographs show where it departs from the
//! model albedo by more than light can explain, and all the views agree.
//!
//! `full` keeps the model albedo's low and middle frequencies: on subjects like the
//! model's own population the fit already found the albedo that explains the photos,
//! and what the delit photos add there is mostly what the fitted light cannot say
//! (ambient occlusion, cast shadows, interreflection, highlights). On skin the model
//! cannot represent (a real scanned texture: Lee Perry-Smith, DESIGN §7b) that
//! choice throws the photos away: `fit-only` measured 4.9 dB under `unwrap-only`.
//!
//! The decision is an empirical-Bayes shrinkage, one gain per colour channel over
//! the whole face:
//!
//! * each view's residual `T_i − albedo` is low-passed (two box passes of
//!   [`LowBandOptions::radius`] texels, weighted by the view's weight; computed at
//!   half the side and resized back): `L_i`; their weighted mean is `L`;
//! * **noise**: the views' spread around `L` over `n_eff − 1` (the variance of a mean
//!   of `n_eff` views: shading that moves with the head's turn under the light);
//!   texels one view alone sees carry no such evidence and are left out;
//! * **floor** ([`LowBandOptions::floor`]): the low-frequency error every view shares
//!   (occlusion and interreflection move with the head, not with the view), which the
//!   spread cannot reveal;
//! * `gain = (1 − (noise² + floor²) / total²)⁺` with `total²` the mean of `L²`: the
//!   share of the residual that is neither.
//!
//! The correction `w · s · gain · L` is added to the albedo: `w` the feathered
//! confidence, `s = q + (1 − q) · gain` with `q = clamp(n_eff − 1, 0, 1)`: a texel one
//! view alone saw carries no spread of its own, so it takes the band at the gain once
//! more (the gain is the evidence, from the texels several views saw, that this
//! subject's band is albedo).
//!
//! The **middle band** ([`LowBandOptions::middle_radius`]) is the same estimate over
//! what the low band left, at a smaller radius, without a floor, and with its gain per
//! channel multiplied by the low band's ([`photo_low_band`] says why).

use rayon::prelude::*;
use serde::Serialize;

use hifihead_core::Image;

use crate::pyramid;

/// Options of the photo low band.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct LowBandOptions {
    /// Radius (texels at a 1024² unwrap; scaled with the unwrap's side) of the two
    /// box passes that low-pass the residual: 12 ≈ a Gaussian of σ ≈ 2.6 mm on the
    /// default layout's face. Finer bands are the consensus residual's (or the
    /// model's).
    pub radius: usize,
    /// RMS (linear albedo units) of the residual all views share that is still light,
    /// not albedo. The synthetic captures of the model's population show a consistent
    /// residual of 0.012–0.022 (red) where the fit's albedo is right; a real scanned
    /// skin texture 0.07 (DESIGN §7b). 0.03 measured no loss on any of eight
    /// synthetic captures.
    pub floor: f32,
    /// Radius (as [`Self::radius`]) of the middle band: a second pass over what the
    /// low band left, with no floor of its own and its gain per channel multiplied by
    /// the low band's (0: no middle band). 2 ≈ σ 0.6 mm on the face, the 640×480
    /// photos' own resolution at half the 1024² unwrap.
    pub middle_radius: usize,
}

impl Default for LowBandOptions {
    fn default() -> Self {
        LowBandOptions { radius: 12, floor: 0.03, middle_radius: 2 }
    }
}

/// What the low band found (`report.json` `texture.low_band`).
#[derive(Clone, Copy, Debug, Serialize)]
pub struct LowBandReport {
    /// RMS of the views' mean low band `L` per channel (RGB) over the texels two or
    /// more views saw.
    pub total_rms: [f32; 3],
    /// RMS of its noise (the views' spread, as the variance of their mean).
    pub noise_rms: [f32; 3],
    pub floor: f32,
    /// The gain applied per channel (0: the model's low band kept).
    pub gain: [f32; 3],
    /// The middle band's own gain per channel (its view spread against its total,
    /// no floor); `None` when it did not run (no low-band gain, or turned off).
    pub middle_own_gain: Option<[f32; 3]>,
    /// The gain applied to the middle band: its own times the low band's.
    pub middle_gain: [f32; 3],
}

/// The correction (3 channels, `rect`'s size: `(x0, y0, width, height)` of the
/// `albedo`'s square) to add to `albedo`, and the report; `None` when no texel of
/// `rect` was seen by two views.
///
/// `textures[i]`, `weights[i]`: view i's delit unwrap and weight (the albedo's size);
/// `w`: the feathered confidence (1 channel, the albedo's size).
///
/// Where the low band took anything and [`LowBandOptions::middle_radius`] is not 0,
/// the middle band follows: the same estimate over the residual the low band left, at
/// that radius, without a floor, its gain per channel multiplied by the low band's.
/// Why the product: on its own the middle band cannot tell light from albedo — the
/// captures of the model's own population show a consistent middle-band residual as
/// large as a real scanned skin's (their moles and freckles photographed off their
/// place, shading in the creases), DESIGN §7b. The low band's gain is the evidence
/// that the model albedo misses this subject's skin at all; where it is 0 the model's
/// middle band is kept too, where it is high the photos' middle band is taken as far
/// as the views agree on it.
pub fn photo_low_band(
    textures: &[Image<f32>],
    weights: &[Image<f32>],
    albedo: &Image<f32>,
    w: &Image<f32>,
    rect: (usize, usize, usize, usize),
    opts: &LowBandOptions,
) -> Option<(Image<f32>, LowBandReport)> {
    let (n, nh) = albedo.dims();
    let (x0, y0, rw, rh) = rect;
    if textures.is_empty()
        || rw == 0
        || rh == 0
        || x0 + rw > n
        || y0 + rh > nh
        || w.dims() != (n, nh)
        || textures.iter().chain(weights).any(|t| t.dims() != (n, nh))
        || textures.len() != weights.len()
        || albedo.channels() != 3
        || w.channels() != 1
        || textures.iter().any(|t| t.channels() != 3)
        || weights.iter().any(|u| u.channels() != 1)
    {
        return None;
    }
    // At half the side (the bands are smooth: a quarter of the work), radii halved.
    let half_radius = |r: usize| (r * n).div_ceil(2048).max(1);
    let (hw, hh) = (rw.div_ceil(2), rh.div_ceil(2));
    let at = |y: usize, x: usize| (y0 + y) * n + x0 + x;
    // Per view: the sums of u·r and u over 2×2 texels (u the view's weight,
    // r = T − albedo).
    let sums: Vec<(Image<f32>, Image<f32>)> = textures
        .par_iter()
        .zip(weights.par_iter())
        .map(|(t, u)| {
            let mut ur = Image::new(hw, hh, 3, 0.0f32);
            let mut uu = Image::new(hw, hh, 1, 0.0f32);
            for y in 0..rh {
                for x in 0..rw {
                    let k = at(y, x);
                    let uk = u.data()[k];
                    if uk <= 0.0 {
                        continue;
                    }
                    let h = (y / 2) * hw + x / 2;
                    uu.data_mut()[h] += uk;
                    for c in 0..3 {
                        ur.data_mut()[h * 3 + c] += uk * (t.data()[k * 3 + c] - albedo.data()[k * 3 + c]);
                    }
                }
            }
            (ur, uu)
        })
        .collect();
    // The feathered confidence at the half size (2×2 means).
    let mut wh = vec![0.0f32; hw * hh];
    let mut cnt = vec![0.0f32; hw * hh];
    for y in 0..rh {
        for x in 0..rw {
            let h = (y / 2) * hw + x / 2;
            wh[h] += w.data()[at(y, x)];
            cnt[h] += 1.0;
        }
    }
    wh.iter_mut().zip(&cnt).for_each(|(v, &c)| *v /= c.max(1.0));
    let blurred = |sums: &[(Image<f32>, Image<f32>)], r: usize| -> Vec<(Image<f32>, Image<f32>)> {
        sums.par_iter().map(|(ur, uu)| (pyramid::box_blur2(ur, r), pyramid::box_blur2(uu, r))).collect()
    };
    let (mut half, low) = band(&blurred(&sums, half_radius(opts.radius)), &wh, (hw, hh), opts.floor, [1.0; 3])?;
    let mut report = LowBandReport {
        total_rms: low.total.map(|v| v.sqrt() as f32),
        noise_rms: low.noise.map(|v| v.sqrt() as f32),
        floor: opts.floor,
        gain: low.gain,
        middle_own_gain: None,
        middle_gain: [0.0; 3],
    };
    if report.gain.iter().all(|&g| g <= 0.0) {
        return Some((Image::new(rw, rh, 3, 0.0f32), report));
    }
    if opts.middle_radius > 0 {
        // The residual the low band left, `r − w·low`: the low band is smooth at 2×2
        // texels, so its sums are u's sums times its half-size value.
        let left: Vec<(Image<f32>, Image<f32>)> = sums
            .into_par_iter()
            .map(|(mut ur, uu)| {
                for (k, px) in ur.data_mut().chunks_mut(3).enumerate() {
                    let uw = uu.data()[k] * wh[k];
                    px.iter_mut().zip(&half.data()[k * 3..k * 3 + 3]).for_each(|(v, l)| *v -= uw * l);
                }
                (ur, uu)
            })
            .collect();
        if let Some((mid, m)) = band(&blurred(&left, half_radius(opts.middle_radius)), &wh, (hw, hh), 0.0, report.gain)
        {
            let g: [f32; 3] = std::array::from_fn(|c| report.gain[c] * m.gain[c]);
            half.data_mut().par_chunks_mut(3).zip(mid.data().par_chunks(3)).for_each(|(o, v)| {
                for c in 0..3 {
                    o[c] += report.gain[c] * v[c];
                }
            });
            report.middle_own_gain = Some(m.gain);
            report.middle_gain = g;
        }
    }
    let mut out = pyramid::resize(&half, rw, rh);
    out.data_mut().par_chunks_mut(rw * 3).enumerate().for_each(|(y, row)| {
        for x in 0..rw {
            let wk = w.data()[at(y, x)];
            row[x * 3..x * 3 + 3].iter_mut().for_each(|v| *v *= wk);
        }
    });
    Some((out, report))
}

/// One band's statistics ([`band`]): mean squares per channel of the views' mean
/// and of its noise, and the gain.
struct BandStats {
    total: [f64; 3],
    noise: [f64; 3],
    gain: [f32; 3],
}

/// From the views' blurred sums (half size `hw × hh`), the band `s · gain · L` at the
/// half size (not yet times the confidence) and its statistics; `None` when no texel
/// was seen by two views. `s = q + (1 − q) · prior · gain`, `q = clamp(n_eff − 1, 0,
/// 1)`: `prior · gain` is the gain the caller applies in the end (the low band's
/// times this one's for the middle band), which a texel one view alone saw takes
/// once more.
fn band(
    per_view: &[(Image<f32>, Image<f32>)],
    wh: &[f32],
    (hw, hh): (usize, usize),
    floor: f32,
    prior: [f32; 3],
) -> Option<(Image<f32>, BandStats)> {
    // Per half-size row: the views' mean band (and how far past one view it is seen:
    // 0 for one view, no evidence; 1 from two equal views on) and the row's sums of
    // the weight, L² and the noise.
    type Row = (Vec<f32>, Vec<f32>, f64, [f64; 3], [f64; 3]);
    let rows: Vec<Row> = (0..hh)
        .into_par_iter()
        .map(|y| {
            let mut low = vec![0.0f32; 3 * hw];
            let mut seen = vec![0.0f32; hw];
            let (mut sw, mut st, mut sn) = (0.0f64, [0.0f64; 3], [0.0f64; 3]);
            for x in 0..hw {
                let k = y * hw + x;
                let b: f32 = per_view.iter().map(|(_, u)| u.data()[k]).sum();
                if b <= 1e-6 {
                    continue;
                }
                let b2: f32 = per_view.iter().map(|(_, u)| u.data()[k] * u.data()[k]).sum();
                let n_eff = b * b / b2.max(1e-12);
                seen[x] = (n_eff - 1.0).clamp(0.0, 1.0);
                for c in 0..3 {
                    low[3 * x + c] = per_view.iter().map(|(a, _)| a.data()[k * 3 + c]).sum::<f32>() / b;
                }
                if n_eff <= 1.01 {
                    continue;
                }
                let wk = wh[k] as f64;
                sw += wk;
                for c in 0..3 {
                    let mean = low[3 * x + c];
                    let spread = per_view
                        .iter()
                        .filter(|(_, u)| u.data()[k] > 1e-6)
                        .map(|(a, u)| {
                            let d = a.data()[k * 3 + c] / u.data()[k] - mean;
                            u.data()[k] * d * d
                        })
                        .sum::<f32>()
                        / b;
                    st[c] += wk * (mean * mean) as f64;
                    sn[c] += wk * (spread / (n_eff - 1.0)) as f64;
                }
            }
            (low, seen, sw, st, sn)
        })
        .collect();
    let (mut sw, mut st, mut sn) = (0.0f64, [0.0f64; 3], [0.0f64; 3]);
    for r in &rows {
        sw += r.2;
        for c in 0..3 {
            st[c] += r.3[c];
            sn[c] += r.4[c];
        }
    }
    if sw <= 0.0 {
        return None;
    }
    let f2 = (floor as f64).powi(2);
    let total = st.map(|v| v / sw);
    let noise = sn.map(|v| v / sw);
    let gain: [f32; 3] = std::array::from_fn(|c| {
        if total[c] > 0.0 {
            (1.0 - (noise[c] + f2) / total[c]).clamp(0.0, 1.0) as f32
        } else {
            0.0
        }
    });
    let mut half = Image::new(hw, hh, 3, 0.0f32);
    if gain.iter().any(|&g| g > 0.0) {
        half.data_mut().par_chunks_mut(hw * 3).zip(rows.par_iter()).for_each(|(row, (low, seen, ..))| {
            for x in 0..hw {
                for c in 0..3 {
                    let sv = seen[x] + (1.0 - seen[x]) * prior[c] * gain[c];
                    row[x * 3 + c] = sv * gain[c] * low[3 * x + c];
                }
            }
        });
    }
    Some((half, BandStats { total, noise, gain }))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Four views of a 64² square: the truth is `albedo + offset(x)` seen through each
    /// view's own smooth light error `err_i(x, y)`.
    fn views(offset: f32, err: f32) -> (Vec<Image<f32>>, Vec<Image<f32>>, Image<f32>, Image<f32>) {
        views_striped(offset, err, 0.0)
    }

    /// As [`views`], with vertical stripes of ±`stripes` and a period of 16 texels on
    /// the truth (a middle-band pattern every view shows).
    fn views_striped(
        offset: f32,
        err: f32,
        stripes: f32,
    ) -> (Vec<Image<f32>>, Vec<Image<f32>>, Image<f32>, Image<f32>) {
        let n = 64;
        let albedo = Image::new(n, n, 3, 0.4f32);
        let w = Image::new(n, n, 1, 1.0f32);
        let (mut ts, mut ws) = (Vec::new(), Vec::new());
        for i in 0..4 {
            let mut t = Image::new(n, n, 3, 0.0f32);
            for y in 0..n {
                for x in 0..n {
                    let phase = i as f32 * 1.7;
                    let e = err * ((x as f32 / 9.0 + phase).sin() + (y as f32 / 11.0 - phase).cos());
                    let o = offset * if x < n / 2 { 1.0 } else { -1.0 }
                        + stripes * if (x / 8) % 2 == 0 { 1.0 } else { -1.0 };
                    for c in 0..3 {
                        t.set(x, y, c, 0.4 + o + e);
                    }
                }
            }
            ts.push(t);
            ws.push(Image::new(n, n, 1, 1.0f32));
        }
        (ts, ws, albedo, w)
    }

    #[test]
    fn the_views_agreed_tone_is_taken_and_their_light_or_a_faint_residual_is_not() {
        let opts = LowBandOptions { radius: 64, floor: 0.03, middle_radius: 0 }; // 4 texels at 64²
        let rect = (0, 0, 64, 64);
        // A large offset all views agree on: taken nearly whole.
        let (t, u, a, w) = views(0.12, 0.0);
        let (corr, rep) = photo_low_band(&t, &u, &a, &w, rect, &opts).unwrap();
        assert!(rep.gain.iter().all(|&g| g > 0.9), "{rep:?}");
        let (l, r) = (corr.get(8, 32, 0), corr.get(56, 32, 0));
        assert!((l - 0.12).abs() < 0.02 && (r + 0.12).abs() < 0.02, "{l} {r}");
        // The same offset under light errors that differ per view: less of it.
        let (t, u, a, w) = views(0.12, 0.08);
        let (_, noisy) = photo_low_band(&t, &u, &a, &w, rect, &opts).unwrap();
        assert!(noisy.noise_rms[0] > 0.01 && noisy.gain[0] < rep.gain[0], "{noisy:?}");
        // Light errors alone: nothing.
        let (t, u, a, w) = views(0.0, 0.08);
        let (corr, rep) = photo_low_band(&t, &u, &a, &w, rect, &opts).unwrap();
        assert_eq!(rep.gain, [0.0; 3], "{rep:?}");
        assert!(corr.data().iter().all(|&v| v == 0.0));
        // A consistent residual under the floor: nothing.
        let (t, u, a, w) = views(0.02, 0.0);
        let (_, rep) = photo_low_band(&t, &u, &a, &w, rect, &opts).unwrap();
        assert_eq!(rep.gain, [0.0; 3], "{rep:?}");
        // One view alone is no evidence.
        let (t, u, a, w) = views(0.12, 0.0);
        assert!(photo_low_band(&t[..1], &u[..1], &a, &w, rect, &opts).is_none());
        // Mismatched sizes are refused, not read out of bounds.
        assert!(photo_low_band(&t, &u, &a, &w, (10, 10, 64, 64), &opts).is_none());
    }

    #[test]
    fn texels_one_view_alone_saw_take_the_band_at_its_gain_again() {
        let opts = LowBandOptions { radius: 64, floor: 0.03, middle_radius: 0 };
        let rect = (0, 0, 64, 64);
        // A consistent offset just over the floor (gain ≈ 0.44); views 1–3 do not see
        // the columns x < 16.
        let (t, mut u, a, w) = views(0.04, 0.0);
        for ui in &mut u[1..] {
            for y in 0..64 {
                for x in 0..16 {
                    ui.set(x, y, 0, 0.0);
                }
            }
        }
        let (corr, rep) = photo_low_band(&t, &u, &a, &w, rect, &opts).unwrap();
        let g = rep.gain[0];
        assert!(g > 0.3 && g < 0.6, "{rep:?}");
        let (one, many) = (corr.get(4, 32, 0), corr.get(24, 32, 0));
        assert!((many - g * 0.04).abs() < 0.005, "{many} against {}", g * 0.04);
        assert!((one - g * many).abs() < 0.005, "one view {one}, several {many}, gain {g}");
    }

    /// The stripes' contrast in `corr` (channel 0): the mean over their light columns
    /// minus the mean over their dark ones, on row 32 away from the step.
    fn stripe_contrast(corr: &Image<f32>) -> f32 {
        let (mut hi, mut lo) = (0.0f32, 0.0f32);
        for x in 4..28 {
            let v = corr.get(x, 32, 0);
            if (x / 8) % 2 == 0 {
                hi += v;
            } else {
                lo += v;
            }
        }
        (hi - lo) / 12.0
    }

    #[test]
    fn the_middle_band_is_taken_only_from_a_subject_whose_broad_tone_the_model_misses() {
        // Half-side radii 2 (low) and 1 (middle) at 64².
        let opts = LowBandOptions { radius: 64, floor: 0.03, middle_radius: 16 };
        let rect = (0, 0, 64, 64);
        let low_only = LowBandOptions { middle_radius: 0, ..opts };
        // A broad offset and stripes that every view shows: the low band's gain is
        // high, so the stripes come in through the middle band.
        let (t, u, a, w) = views_striped(0.12, 0.0, 0.05);
        let (corr, rep) = photo_low_band(&t, &u, &a, &w, rect, &opts).unwrap();
        let (low, low_rep) = photo_low_band(&t, &u, &a, &w, rect, &low_only).unwrap();
        assert!(rep.gain.iter().all(|&g| g > 0.9), "{rep:?}");
        assert_eq!(rep.gain, low_rep.gain);
        assert!(low_rep.middle_own_gain.is_none() && low_rep.middle_gain == [0.0; 3]);
        let own = rep.middle_own_gain.expect("the middle band ran");
        assert!(own.iter().all(|&g| g > 0.8), "{rep:?}");
        for c in 0..3 {
            assert!((rep.middle_gain[c] - own[c] * rep.gain[c]).abs() < 1e-6);
        }
        let (with, without) = (stripe_contrast(&corr), stripe_contrast(&low));
        assert!(with > 0.05 && with > 2.0 * without, "stripes {with} with the middle band, {without} without");
        // The same stripes where the model's broad tone is right: the low band takes
        // nothing, and neither does the middle band (on their own, views agreeing on a
        // middle-band pattern is what creases and misplaced moles do too).
        let (t, u, a, w) = views_striped(0.0, 0.0, 0.05);
        let (corr, rep) = photo_low_band(&t, &u, &a, &w, rect, &opts).unwrap();
        assert_eq!(rep.gain, [0.0; 3], "{rep:?}");
        assert!(rep.middle_own_gain.is_none());
        assert!(corr.data().iter().all(|&v| v == 0.0));
        // Stripes that differ per view (light): the middle band's own gain falls.
        let (t, u, a, w) = views_striped(0.12, 0.08, 0.05);
        let (_, noisy) = photo_low_band(&t, &u, &a, &w, rect, &opts).unwrap();
        let own_noisy = noisy.middle_own_gain.expect("the middle band ran");
        assert!(own_noisy[0] < own[0], "{own_noisy:?} against {own:?}");
    }
}
