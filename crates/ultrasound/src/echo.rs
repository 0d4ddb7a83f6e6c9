//! The pixels of a frame from its scan lines: per line, walking down it, the diffuse echo of
//! each medium's speckle attenuated by the round trip, the specular echoes of its interfaces,
//! the lung's reverberations and the needle's shaft, ring-down and tip; then the time-gain
//! compensation and gain, the lateral point spread across the lines, and log compression into
//! 8 bits (the physics is in `crate::bmode`'s docs).

use crate::acoustics::{Medium, STEEL_IMPEDANCE_MRAYL, reflection};
use crate::bmode::{FrameRequest, NO_TISSUE, NeedleState};
use crate::imaging::{ELEVATION_SIGMA_MM, Imaging, LATERAL_SIGMA_MM, PULSE_SIGMA_MM, WHITE_DB};
use crate::lines::Line;
use crate::speckle::{septa, speckle};
use clem_geom::DVec3;
use clem_scene::TissueRole;
use rayon::prelude::*;

/// Gain of a specular interface over the diffuse echo of muscle (chosen: a fat/muscle
/// interface, |r| = 0.10, shows about 10 dB over the muscle's speckle, as fascia does).
const SPECULAR_GAIN: f64 = 30.0;

/// Reflection of the probe face for the A-lines' round trips (chosen: the lens and matching
/// layers return about half of the amplitude).
const FACE_REFLECTION: f64 = 0.5;

/// The fat septa's echo over the fat's own, as an amplitude factor less one (chosen: septa
/// show about as bright as muscle).
const FAT_SEPTA_GAIN: f64 = 4.0;

/// The ring-down spacing under the needle, mm (chosen: one shaft diameter per round trip).
const RINGDOWN_MM: f64 = 1.27;

/// Echoes of the ring-down tail and their decay per echo (chosen).
const RINGDOWN_ECHOES: usize = 3;
const RINGDOWN_DECAY: f64 = 0.35;

/// The tip's echo over the shaft's (chosen: the bevel scatters back at any angle).
const TIP_GAIN: f64 = 2.0;

/// The grey levels and labels of a frame, row-major from the top-left, from its lines (one
/// per image column, `None` outside the aperture: black, no tissue).
pub(crate) fn image(lines: &[Option<Line>], req: &FrameRequest) -> (Vec<u8>, Vec<u16>) {
    let im = &req.imaging;
    let (w, h) = (im.width_px as usize, im.height_px as usize);
    let mm = im.mm_per_px();
    // Columns in parallel: each makes its own column, then they are transposed into rows.
    let columns: Vec<(Vec<f32>, Vec<u16>)> = lines
        .par_iter()
        .enumerate()
        .map(|(i, line)| match line {
            Some(line) => column(line, req, im.line_x_mm(i), h, mm),
            None => (vec![0.0; h], vec![NO_TISSUE; h]),
        })
        .collect();
    let mut rows = vec![0.0f32; w * h];
    let mut labels = vec![NO_TISSUE; w * h];
    for (i, (col, col_labels)) in columns.iter().enumerate() {
        for j in 0..h {
            rows[j * w + i] = col[j];
            labels[j * w + i] = col_labels[j];
        }
    }
    let lit: Vec<bool> = lines.iter().map(Option::is_some).collect();
    (grey(&rows, &lit, im), labels)
}

/// The 8-bit grey levels of the intensities `rows` (row-major, after time-gain compensation
/// and gain) on the `lit` columns: the lateral point spread (the beam is wider than the pulse
/// is long, so the speckle and the echoes are smeared across neighbouring lines), then log
/// compression over the dynamic range below [`WHITE_DB`].
fn grey(rows: &[f32], lit: &[bool], im: &Imaging) -> Vec<u8> {
    let w = im.width_px as usize;
    let sigma_px = LATERAL_SIGMA_MM / im.mm_per_px();
    let radius = (2.0 * sigma_px).ceil() as usize;
    let kernel: Vec<f32> = (0..=radius)
        .map(|k| (-0.5 * (k as f64 / sigma_px.max(1e-6)).powi(2)).exp() as f32)
        .collect();
    let norm: f32 = kernel[0] + 2.0 * kernel[1..].iter().sum::<f32>();
    let floor_level = (WHITE_DB - im.dynamic_range_db) as f32;
    let range = im.dynamic_range_db as f32;
    let mut pixels = vec![0u8; rows.len()];
    pixels
        .par_chunks_mut(w)
        .zip(rows.par_chunks(w))
        .for_each(|(row, src)| {
            for i in 0..w {
                if !lit[i] {
                    continue;
                }
                let mut acc = kernel[0] * src[i];
                for (k, &g) in kernel.iter().enumerate().skip(1) {
                    let left = i.checked_sub(k).map_or(0.0, |l| src[l]);
                    let right = src.get(i + k).copied().unwrap_or(0.0);
                    acc += g * (left + right);
                }
                let level = 10.0 * (acc / norm).max(1e-30).log10();
                let v = (level - floor_level) / range;
                row[i] = (255.0 * v.clamp(0.0, 1.0)).round() as u8;
            }
        });
    pixels
}

/// The pleura's echo on a line: its image depth (mm), amplitude and |r|.
type Pleura = (f64, f64, f64);

/// What walking down a line gives, per pixel of the imaged depth.
struct Walk {
    /// Diffuse intensity (amplitude squared), before time-gain compensation.
    intensity: Vec<f64>,
    /// One-way attenuation down to the pixel, dB.
    att_db: Vec<f64>,
    /// Specular echoes: (pressed image depth, mm; amplitude).
    echoes: Vec<(f64, f64)>,
    /// The pleura, when the line reaches the lung.
    pleura: Option<Pleura>,
    /// The scene tissue at each pixel of the column (all `h` of them), or [`NO_TISSUE`].
    labels: Vec<u16>,
}

/// One image column of `h` pixels at `mm` per pixel for `line`, at lateral `x_mm`:
/// intensities after time-gain compensation and gain, and labels, top to bottom.
fn column(line: &Line, req: &FrameRequest, x_mm: f64, h: usize, mm: f64) -> (Vec<f32>, Vec<u16>) {
    let im = &req.imaging;
    let f = im.frequency_mhz;
    let depth_px = ((im.depth_mm / mm).floor() as usize).min(h);
    let Walk {
        mut intensity,
        att_db,
        mut echoes,
        pleura,
        labels,
    } = walk(line, req, x_mm, depth_px, h, mm);
    if let Some(pleura) = pleura
        && pleura.0 > 1.0
    {
        reverberations(&mut echoes, pleura, &att_db, mm, im.depth_mm);
    }
    draw_echoes(&mut intensity, &echoes, PULSE_SIGMA_MM.max(0.6 * mm), mm);
    if let Some(n) = &req.needle {
        needle_echoes(&mut intensity, &att_db, req, x_mm, mm, n);
    }
    let tgc = 2.0 * im.tgc_db_cm_mhz * f / 10.0;
    let mut out = vec![0.0f32; h];
    for j in 0..depth_px {
        let zeta = (j as f64 + 0.5) * mm;
        out[j] = (intensity[j] * db(2.0 * (tgc * zeta + im.gain_db))) as f32;
    }
    (out, labels)
}

/// Walks down `line` (at lateral `x_mm`) over `depth_px` pixels of a column `h` high: at each
/// pixel, crossing every interface above it (attenuating over the stretch, then the
/// interface's transmission loss, and recording its specular echo), the diffuse echo of the
/// medium's speckle at the undeformed point.
fn walk(line: &Line, req: &FrameRequest, x_mm: f64, depth_px: usize, h: usize, mm: f64) -> Walk {
    let f = req.imaging.frequency_mhz;
    let mut walk = Walk {
        intensity: vec![0.0f64; depth_px],
        att_db: vec![0.0f64; depth_px],
        echoes: Vec::with_capacity(16),
        pleura: None,
        labels: vec![NO_TISSUE; h],
    };
    let comp = &line.compression;
    let mut seg = 0usize;
    let mut att = 0.0f64; // one-way, dB
    let mut prev_z: Option<f64> = None; // image depth of the previous pixel
    for j in 0..depth_px {
        let zeta = (j as f64 + 0.5) * mm;
        let t = comp.rest_of(req.press_mm + zeta);
        // Cross every boundary up to t: attenuate over the stretch, then the interface.
        let mut z_from = prev_z.unwrap_or(0.0);
        while seg + 1 < line.segments.len() && line.segments[seg + 1].t0 <= t {
            let next = line.segments[seg + 1];
            let zb = (comp.pressed_of(next.t0) - req.press_mm).clamp(z_from, zeta);
            att += line.segments[seg].medium.acoustic().attenuation_db_cm_mhz * f * (zb - z_from)
                / 10.0;
            z_from = zb;
            let z1 = line.segments[seg].medium.acoustic().impedance_mrayl;
            let z2 = next.medium.acoustic().impedance_mrayl;
            let r = reflection(z1, z2);
            let amp = SPECULAR_GAIN * r.abs() * next.cos * next.cos * db(-2.0 * att);
            if zb > 0.0 {
                walk.echoes.push((zb, amp));
            }
            if matches!(next.medium, Medium::Tissue(TissueRole::Lung)) && walk.pleura.is_none() {
                walk.pleura = Some((zb, amp, r.abs()));
            }
            att += -10.0 * (1.0 - r * r).max(1e-6).log10();
            seg += 1;
        }
        let s = line.segments[seg];
        att += s.medium.acoustic().attenuation_db_cm_mhz * f * (zeta - z_from) / 10.0;
        prev_z = Some(zeta);
        walk.att_db[j] = att;
        let material = req.pose.point(x_mm, t, 0.0);
        let a = s.medium.acoustic();
        let texture = if s.medium == Medium::Tissue(TissueRole::Fat) {
            1.0 + FAT_SEPTA_GAIN * septa(material)
        } else {
            1.0
        };
        let diffuse = if a.echo_db > -60.0 {
            db(a.echo_db) * texture * speckle(material) * db(-2.0 * att)
        } else {
            0.0
        };
        walk.intensity[j] = diffuse * diffuse;
        walk.labels[j] = s.label;
    }
    walk
}

/// The lung's reverberations: the pleural echo comes back again after each round trip
/// between the pleura and the face (A-lines at multiples of its depth, to `depth_mm`).
fn reverberations(
    echoes: &mut Vec<(f64, f64)>,
    (zp, amp, r): Pleura,
    att_db: &[f64],
    mm: f64,
    depth_mm: f64,
) {
    let mut a = amp;
    let round_trip = db(-2.0 * att_at(att_db, zp, mm));
    for k in 2..=8 {
        a *= r * FACE_REFLECTION * round_trip;
        let z = zp * k as f64;
        if z > depth_mm {
            break;
        }
        echoes.push((z, a));
    }
}

/// Adds the specular `echoes` (image depth, mm; amplitude) to the column's `intensity`, each
/// drawn as the pulse's Gaussian of σ `sigma` mm along the beam.
fn draw_echoes(intensity: &mut [f64], echoes: &[(f64, f64)], sigma: f64, mm: f64) {
    let depth_px = intensity.len();
    for &(zb, amp) in echoes {
        let lo = (((zb - 4.0 * sigma) / mm).floor().max(0.0)) as usize;
        let hi = (((zb + 4.0 * sigma) / mm).ceil() as usize).min(depth_px);
        for (j, v) in intensity.iter_mut().enumerate().take(hi).skip(lo) {
            let z = (j as f64 + 0.5) * mm;
            let g = (-0.5 * ((z - zb) / sigma).powi(2)).exp();
            *v += (amp * g).powi(2);
        }
    }
}

/// The attenuation at image depth `z` from the per-pixel table.
fn att_at(att_db: &[f64], z: f64, mm: f64) -> f64 {
    let j = ((z / mm).floor() as usize).min(att_db.len().saturating_sub(1));
    att_db.get(j).copied().unwrap_or(0.0)
}

/// Amplitude of a level in dB.
fn db(level_db: f64) -> f64 {
    (level_db * (std::f64::consts::LN_10 / 20.0)).exp()
}

/// The needle's shaft, ring-down and tip on one column.
fn needle_echoes(
    intensity: &mut [f64],
    att_db: &[f64],
    req: &FrameRequest,
    x_mm: f64,
    mm: f64,
    n: &NeedleState,
) {
    let pose = &req.pose;
    let e0 = pose.local(n.entry_mm);
    let tip = pose.local(n.tip_mm());
    // Quick reject: the column far from the shaft's lateral span.
    let (xa, xb) = (e0.x.min(tip.x), e0.x.max(tip.x));
    if x_mm < xa - 3.0 || x_mm > xb + 3.0 {
        return;
    }
    let r_steel = reflection(1.7, STEEL_IMPEDANCE_MRAYL);
    // Specular return off the shaft: cos⁴ of the angle between the beam and the shaft's normal
    // in the plane (chosen; a steep needle returns less, as on scanners).
    let dir = DVec3::new(
        n.direction.dot(pose.lateral),
        n.direction.dot(pose.axial),
        0.0,
    );
    let cos_beam = (1.0 - dir.y * dir.y / dir.length_squared().max(1e-12))
        .max(0.0)
        .sqrt();
    let shaft_amp = SPECULAR_GAIN * r_steel * (0.15 + 0.85 * cos_beam.powi(4));
    let seg = tip - e0;
    let len2 = seg.length_squared().max(1e-12);
    let elevation_weight = |e: f64| {
        let d = (e.abs() - clem_sim::needle::NEEDLE_RADIUS_MM).max(0.0);
        (-0.5 * (d / ELEVATION_SIGMA_MM).powi(2)).exp()
    };
    let shaft = |p: DVec3| {
        let s = ((p - e0).dot(seg) / len2).clamp(0.0, 1.0);
        let c = e0 + s * seg;
        let d = p - c;
        let in_plane = (d.x * d.x + d.y * d.y).sqrt();
        let r = (in_plane - clem_sim::needle::NEEDLE_RADIUS_MM * 0.5).max(0.0);
        elevation_weight(c.z) * (-0.5 * (r / PULSE_SIGMA_MM.max(0.5 * mm)).powi(2)).exp()
    };
    let tip_sigma = 0.5f64.max(mm);
    for (j, v) in intensity.iter_mut().enumerate() {
        let zeta = (j as f64 + 0.5) * mm;
        // The image point in the probe frame (world, the face pressed in).
        let p = DVec3::new(x_mm, req.press_mm + zeta, 0.0);
        let loss = db(-2.0 * att_db[j]);
        let mut a = shaft_amp * shaft(p);
        let mut decay = 1.0;
        for k in 1..=RINGDOWN_ECHOES {
            decay *= RINGDOWN_DECAY;
            a += shaft_amp * decay * shaft(p - DVec3::new(0.0, RINGDOWN_MM * k as f64, 0.0));
        }
        let dt = p - tip;
        let tip_r2 = dt.x * dt.x + dt.y * dt.y;
        a += TIP_GAIN
            * SPECULAR_GAIN
            * r_steel
            * elevation_weight(tip.z)
            * (-0.5 * tip_r2 / (tip_sigma * tip_sigma)).exp();
        *v += (a * loss).powi(2);
    }
}
